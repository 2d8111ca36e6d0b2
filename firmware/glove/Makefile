# Glove firmware builds with Debian's packages (no internet needed):
#   make uno            UNO ELF + HEX with gcc-avr, avr-libc and Debian's Arduino core; checks the budget
#   make flash PORT=/dev/ttyACM0   flash the HEX with avrdude (Arduino bootloader, 115200 baud)
#   make native-tests   doctest binaries with g++ and address/undefined sanitizers
#   make fuzz           libFuzzer target for the frame reader + scheduler (clang)
# platformio.ini at the repository root builds the same sources for users who prefer `pio`.

ROOT      := $(abspath ../..)
BUILD     ?= $(ROOT)/build
GLOVE     := $(abspath .)

HEADERS   := $(wildcard include/*.h src/core/*.h)
CORE_SRCS := $(wildcard src/core/*.cpp)

# ---------------------------------------------------------------- native tests (host g++)
CXX_NATIVE   ?= g++
NATIVE_FLAGS := -std=gnu++11 -O1 -g -Wall -Wextra -Werror -fno-omit-frame-pointer \
                -fsanitize=address,undefined -fno-sanitize-recover=all \
                -Iinclude -Isrc -I/usr/include/doctest
# Suites are directories (test/test_custom_runner.py is PlatformIO's offline test runner).
TEST_DIRS    := $(patsubst %/,%,$(wildcard test/test_*/))
TEST_BINS    := $(patsubst test/%,$(BUILD)/native/%,$(TEST_DIRS))

.PHONY: native-tests uno size-check flash fuzz clean
.SECONDEXPANSION:

native-tests: $(TEST_BINS)

$(BUILD)/native/%: $$(wildcard test/%/*.cpp) $$(wildcard test/%/*.inc) $$(wildcard test/%/*.h) test/doctest_main.h $(wildcard test/support/*.h) $(CORE_SRCS) $(HEADERS)
	@mkdir -p $(dir $@)
	$(CXX_NATIVE) $(NATIVE_FLAGS) -Itest $(filter %.cpp,$^) -o $@

# ---------------------------------------------------------------- UNO (avr-gcc + Arduino core)
ARDUINO_AVR ?= /usr/share/arduino/hardware/arduino/avr
CORE_DIR    := $(ARDUINO_AVR)/cores/arduino
VARIANT_DIR := $(ARDUINO_AVR)/variants/standard
UNO_BUILD   := $(BUILD)/uno
MCU         := atmega328p
# Flags follow Debian's Arduino platform.txt; DECIMAL_DIG is missing from gcc-avr 5.4's float.h.
AVR_DEFS    := -mmcu=$(MCU) -DF_CPU=16000000L -DARDUINO=10819 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR \
               -DDECIMAL_DIG=__DECIMAL_DIG__ $(TEST_DEFS)
# TEST_DEFS: test-only builds into their own BUILD (e.g. -DSWARMTOUCH_TEST_HANG_AT_MS=600 for the
# MCU watchdog's simavr test); never for a board.
AVR_INCS    := -I$(CORE_DIR) -I$(VARIANT_DIR) -Iinclude -Isrc
AVR_CFLAGS  := -g -Os -std=gnu11 -ffunction-sections -fdata-sections -flto -fno-fat-lto-objects $(AVR_DEFS) $(AVR_INCS)
AVR_CXXFLAGS:= -g -Os -std=gnu++11 -fno-exceptions -fno-rtti -ffunction-sections -fdata-sections \
               -fno-threadsafe-statics -flto $(AVR_DEFS) $(AVR_INCS)
# Our own sources build with warnings as errors; the Arduino core keeps its own (-w) settings.
OWN_WARN    := -Wall -Wextra -Werror
AVR_LDFLAGS := -Os -g -flto -fuse-linker-plugin -Wl,--gc-sections -mmcu=$(MCU)

ARDUINO_C   := $(wildcard $(CORE_DIR)/*.c)
ARDUINO_CPP := $(wildcard $(CORE_DIR)/*.cpp)
ARDUINO_S   := $(wildcard $(CORE_DIR)/*.S)
ARDUINO_OBJ := $(patsubst $(CORE_DIR)/%,$(UNO_BUILD)/arduino/%.o,$(ARDUINO_C) $(ARDUINO_CPP) $(ARDUINO_S))
FW_SRCS     := src/main.cpp $(CORE_SRCS)
FW_OBJ      := $(patsubst %,$(UNO_BUILD)/fw/%.o,$(FW_SRCS))

uno: $(UNO_BUILD)/glove.hex size-check

$(UNO_BUILD)/arduino/%.c.o: $(CORE_DIR)/%.c
	@mkdir -p $(dir $@)
	avr-gcc -c -w $(AVR_CFLAGS) $< -o $@
$(UNO_BUILD)/arduino/%.cpp.o: $(CORE_DIR)/%.cpp
	@mkdir -p $(dir $@)
	avr-g++ -c -w $(AVR_CXXFLAGS) $< -o $@
$(UNO_BUILD)/arduino/%.S.o: $(CORE_DIR)/%.S
	@mkdir -p $(dir $@)
	avr-gcc -c -g -x assembler-with-cpp -flto $(AVR_DEFS) $(AVR_INCS) $< -o $@
$(UNO_BUILD)/libarduino.a: $(ARDUINO_OBJ)
	avr-gcc-ar rcs $@ $^

$(UNO_BUILD)/fw/%.cpp.o: %.cpp $(HEADERS)
	@mkdir -p $(dir $@)
	avr-g++ -c $(OWN_WARN) $(AVR_CXXFLAGS) $< -o $@

$(UNO_BUILD)/glove.elf: $(FW_OBJ) $(UNO_BUILD)/libarduino.a
	avr-gcc $(AVR_LDFLAGS) -o $@ $(FW_OBJ) $(UNO_BUILD)/libarduino.a -lm

$(UNO_BUILD)/glove.hex: $(UNO_BUILD)/glove.elf
	avr-objcopy -O ihex -R .eeprom $< $@

size-check: $(UNO_BUILD)/glove.elf
	@avr-size -C --mcu=$(MCU) $<
	@python3 $(ROOT)/firmware/glove/tools/check_size.py $<

PORT ?=
flash: $(UNO_BUILD)/glove.hex
	@test -n "$(PORT)" || { echo "Say which serial port the UNO is on: make flash PORT=/dev/ttyACM0" >&2; exit 2; }
	avrdude -p m328p -c arduino -P $(PORT) -b 115200 -D -U flash:w:$<:i

# ---------------------------------------------------------------- fuzzing (clang libFuzzer)
FUZZ_FLAGS := -std=gnu++11 -O1 -g -fsanitize=fuzzer,address,undefined -Iinclude -Isrc
fuzz: $(BUILD)/fuzz/fuzz_glove

$(BUILD)/fuzz/fuzz_glove: test/fuzz/fuzz_glove.cpp $(CORE_SRCS) $(HEADERS)
	@mkdir -p $(dir $@)
	clang++ $(FUZZ_FLAGS) test/fuzz/fuzz_glove.cpp $(CORE_SRCS) -o $@

clean:
	rm -rf $(BUILD)/native $(BUILD)/uno $(BUILD)/fuzz
