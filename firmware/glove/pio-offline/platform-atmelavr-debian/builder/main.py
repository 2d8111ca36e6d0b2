"""SCons builder of the offline AVR platform: Debian's gcc-avr, binutils-avr and avrdude.

The flags are those of firmware/glove/Makefile (which follow Debian's Arduino platform.txt), so
both routes build the same ELF. The C++ standard is not set here: it is the project's choice
(platformio.ini, [env] build_flags), as with PlatformIO's own atmelavr platform.
"""

from os.path import join

from SCons.Script import AlwaysBuild, Builder, COMMAND_LINE_TARGETS, Default, DefaultEnvironment

env = DefaultEnvironment()

env.Replace(
    AR="avr-gcc-ar",
    AS="avr-as",
    CC="avr-gcc",
    CXX="avr-g++",
    # The Makefile links with avr-gcc too (nothing from libstdc++ is used).
    LINK="avr-gcc",
    GDB="avr-gdb",
    OBJCOPY="avr-objcopy",
    RANLIB="avr-gcc-ranlib",
    SIZETOOL="avr-size",
    ARFLAGS=["rc"],
    # What PlatformIO's checkprogsize counts: flash = .text + .data, RAM = .data + .bss + .noinit.
    SIZEPROGREGEXP=r"^(?:\.text|\.data|\.bootloader)\s+(\d+).*",
    SIZEDATAREGEXP=r"^(?:\.data|\.bss|\.noinit)\s+(\d+).*",
    SIZECHECKCMD="$SIZETOOL -A -d $SOURCES",
    SIZEPRINTCMD="$SIZETOOL --mcu=$BOARD_MCU -C -d $SOURCES",
    PROGSUFFIX=".elf",
)

env.Append(
    ASFLAGS=["-x", "assembler-with-cpp"],
    CFLAGS=["-std=gnu11", "-fno-fat-lto-objects"],
    CCFLAGS=["-g", "-Os", "-ffunction-sections", "-fdata-sections", "-flto", "-mmcu=$BOARD_MCU"],
    CXXFLAGS=["-fno-exceptions", "-fno-rtti", "-fno-threadsafe-statics"],
    CPPDEFINES=[("F_CPU", "$BOARD_F_CPU")],
    LINKFLAGS=["-Os", "-g", "-flto", "-fuse-linker-plugin", "-Wl,--gc-sections", "-mmcu=$BOARD_MCU"],
    LIBS=["m"],
    BUILDERS=dict(
        ElfToHex=Builder(
            action=env.VerboseAction("$OBJCOPY -O ihex -R .eeprom $SOURCES $TARGET", "Building $TARGET"),
            suffix=".hex",
        )
    ),
)
# Assembler sources get the MCU and optimisation flags too (-x assembler-with-cpp mode).
env.Append(ASFLAGS=env.get("CCFLAGS", [])[:])

if env.get("PROGNAME", "program") == "program":
    env.Replace(PROGNAME="firmware")

if "nobuild" in COMMAND_LINE_TARGETS:
    target_elf = join("$BUILD_DIR", "${PROGNAME}.elf")
    target_hex = join("$BUILD_DIR", "${PROGNAME}.hex")
else:
    target_elf = env.BuildProgram()
    target_hex = env.ElfToHex(join("$BUILD_DIR", "${PROGNAME}"), target_elf)

AlwaysBuild(env.Alias("nobuild", target_hex))
target_buildprog = env.Alias("buildprog", target_hex, target_hex)
target_size = env.Alias("size", target_elf, env.VerboseAction("$SIZEPRINTCMD", "Calculating size $SOURCE"))
AlwaysBuild(target_size)


def _before_upload(target, source, env):  # pylint: disable=unused-argument
    """Find the port (or take --upload-port) and add avrdude's port and speed options."""
    env.AutodetectUploadPort()
    env.Append(UPLOADERFLAGS=["-P", '"$UPLOAD_PORT"'])
    if env.subst("$UPLOAD_SPEED"):
        env.Append(UPLOADERFLAGS=["-b", "$UPLOAD_SPEED"])


# Debian's avrdude with its own /etc/avrdude.conf, as `make flash` runs it: the UNO's Arduino
# bootloader speaks STK500v1 ("-c arduino"); -D keeps the bootloader's chip-erase-free writes.
env.Replace(
    UPLOADER="avrdude",
    UPLOADERFLAGS=["-p", "$BOARD_MCU", "-c", "$UPLOAD_PROTOCOL", "-D"],
    UPLOADCMD="$UPLOADER $UPLOADERFLAGS -U flash:w:$SOURCES:i",
)
AlwaysBuild(
    env.Alias(
        "upload",
        target_hex,
        [
            env.VerboseAction(_before_upload, "Looking for upload port..."),
            env.VerboseAction("$UPLOADCMD", "Uploading $SOURCE"),
        ],
    )
)

Default([target_buildprog, target_size])
