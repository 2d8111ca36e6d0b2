/// @file
/// main() for every native test binary. PlatformIO's doctest runner needs successful cases
/// reported and a zero exit code (it parses the output); our Makefile route runs the binaries
/// from pytest with a JUnit report instead, so those options apply under PlatformIO only.
#ifndef SWARMTOUCH_DOCTEST_MAIN_H
#define SWARMTOUCH_DOCTEST_MAIN_H

#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest.h>

int main(int argc, char** argv) {
  doctest::Context context;
#ifdef PLATFORMIO
  context.setOption("success", true);
  context.setOption("no-exitcode", true);
#endif
  context.applyCommandLine(argc, argv);
  return context.run();
}

#endif  // SWARMTOUCH_DOCTEST_MAIN_H
