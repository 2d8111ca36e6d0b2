# Glove emulator: the glove firmware's core compiled natively with a host clock.
#   make -C sim/glove_emulator BUILD=$PWD/build      ->  build/sim/glove_emulator
# The core sources are the same files the UNO build compiles (firmware/glove/src/core/*.cpp);
# nothing here is a copy of firmware logic.

ROOT     := $(abspath ../..)
BUILD    ?= $(ROOT)/build
GLOVE    := $(ROOT)/firmware/glove
OUT      := $(BUILD)/sim/glove_emulator

CORE_SRCS := $(wildcard $(GLOVE)/src/core/*.cpp)
CORE_HDRS := $(wildcard $(GLOVE)/src/core/*.h $(GLOVE)/include/*.h)
EMU_SRCS  := $(wildcard *.cpp)
EMU_HDRS  := $(wildcard *.h)

CXX      ?= g++
CXXFLAGS := -std=gnu++11 -O2 -g -Wall -Wextra -Werror -I$(GLOVE)/include -I$(GLOVE)/src -I.

.PHONY: all clean
all: $(OUT)

$(OUT): $(EMU_SRCS) $(EMU_HDRS) $(CORE_SRCS) $(CORE_HDRS) Makefile
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $(EMU_SRCS) $(CORE_SRCS) -o $@.tmp
	@mv $@.tmp $@

clean:
	rm -f $(OUT)
