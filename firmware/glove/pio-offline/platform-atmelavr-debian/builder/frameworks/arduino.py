"""The Arduino framework from Debian's arduino-core-avr (/usr/share/arduino/hardware/arduino/avr).

Builds the core (cores/arduino) and the board's variant into a library, with the core's own
relaxed warnings (-w), as firmware/glove/Makefile does: -Werror is for our sources only
(platformio.ini, build_src_flags).
"""

import os
import sys

from SCons.Script import DefaultEnvironment

env = DefaultEnvironment()
board = env.BoardConfig()

ARDUINO_AVR = os.environ.get("ARDUINO_AVR", "/usr/share/arduino/hardware/arduino/avr")
CORE_DIR = os.path.join(ARDUINO_AVR, "cores", board.get("build.core"))
VARIANT_DIR = os.path.join(ARDUINO_AVR, "variants", board.get("build.variant"))
if not os.path.isdir(CORE_DIR):
    sys.stderr.write(
        f"Error: Debian's Arduino core is not at {CORE_DIR}: install it "
        "(sudo apt-get install arduino-core-avr) or set ARDUINO_AVR to its avr directory\n"
    )
    env.Exit(1)

env.Append(
    CPPDEFINES=[
        # Debian's Arduino IDE 1.8.19, as in the Makefile.
        ("ARDUINO", 10819),
        "ARDUINO_ARCH_AVR",
        # gcc-avr 5.4's float.h lacks DECIMAL_DIG, which the core's Print.cpp uses.
        ("DECIMAL_DIG", "__DECIMAL_DIG__"),
    ],
    CPPPATH=[CORE_DIR, VARIANT_DIR],
)

core_env = env.Clone()
own_warnings = ("-Wall", "-Wextra", "-Werror")
core_env.Replace(CCFLAGS=[f for f in core_env["CCFLAGS"] if f not in own_warnings] + ["-w"])
env.Prepend(
    LIBS=[
        core_env.BuildLibrary(os.path.join("$BUILD_DIR", "FrameworkArduinoVariant"), VARIANT_DIR),
        core_env.BuildLibrary(os.path.join("$BUILD_DIR", "FrameworkArduino"), CORE_DIR),
    ]
)
