# The simavr harness for the glove's UNO firmware:
#   make -C sim/simavr BUILD=$PWD/build     -> $(BUILD)/simavr/glove_harness
# Needs Debian's simavr and libsimavr-dev. pkg-config's simavr.pc names libelf as a private
# requirement, which breaks `pkg-config --cflags simavr` without libelf-dev; the shared library
# brings libelf itself, so fall back to Debian's paths when pkg-config cannot answer.

ROOT   := $(abspath ../..)
BUILD  ?= $(ROOT)/build
OUT    := $(BUILD)/simavr
CC     ?= cc

SIMAVR_CFLAGS := $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
SIMAVR_LIBS   := $(shell pkg-config --libs simavr 2>/dev/null || echo -lsimavr)
SIMAVR_HEADER := $(firstword $(wildcard $(patsubst -I%,%/sim_avr.h,$(filter -I%,$(SIMAVR_CFLAGS)))))
CFLAGS  ?= -O2 -g
CFLAGS  += -std=gnu11 -Wall -Wextra -Werror $(SIMAVR_CFLAGS)

SRCS := glove_harness.c duty_meter.c probe.c script.c
HDRS := $(wildcard *.h)

.PHONY: all clean
all: $(OUT)/glove_harness

$(OUT)/glove_harness: $(SRCS) $(HDRS) Makefile
	@mkdir -p $(OUT)
	@test -n "$(SIMAVR_HEADER)" || { echo "simavr headers not found: apt-get install simavr libsimavr-dev" >&2; exit 1; }
	$(CC) $(CFLAGS) $(SRCS) -o $@ $(SIMAVR_LIBS)

clean:
	rm -rf $(OUT)
