"""SCons builder of the offline native platform: the host's gcc/g++ (Debian), no packages.

PlatformIO's own ``native`` platform does the same with whatever compiler it finds; this one
names the compiler, so the offline route always builds with the g++ the Makefile route uses.
"""

from SCons.Script import AlwaysBuild, Default, DefaultEnvironment

env = DefaultEnvironment()

env.Replace(
    AR="ar",
    AS="as",
    CC="gcc",
    CXX="g++",
    LINK="g++",
    RANLIB="ranlib",
    SIZETOOL="size",
    SIZEPRINTCMD="$SIZETOOL $SOURCES",
)

program = env.BuildProgram()
AlwaysBuild(env.Alias("size", program, env.VerboseAction("$SIZEPRINTCMD", "Calculating size $SOURCE")))
Default([program])
