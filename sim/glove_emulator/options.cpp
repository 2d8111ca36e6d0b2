#include "options.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

namespace emulator {

namespace {

const char USAGE[] =
    "usage: glove_emulator [--clock real|stepped] [--uart-fd FD] [--link PATH] [--baud N]\n"
    "                      [--start-ms N] [--eeprom FILE] [--eeprom-fails] [--supply-mv MV]\n"
    "Runs the glove firmware's core with its UART on a new pty (or FD). stdout: one JSON object\n"
    "per line (ready, motor, time, counters, error). stdin: commands, one per line:\n"
    "  advance MS   (stepped clock) process waiting UART bytes, then advance MS milliseconds\n"
    "  stall MS     (stepped clock) as advance, but one tick at the end: a real-time run starved\n"
    "  now          print the glove clock\n"
    "  counters     print the glove's frame counters\n"
    "  supply MV    set the supply voltage the glove measures (reported in Status)\n"
    "  quit         exit (so does end of input)\n";

bool parseUint(const char* text, uint32_t& out) {
  char* end = nullptr;
  const unsigned long long v = strtoull(text, &end, 10);
  if (end == text || *end != '\0' || v > 0xFFFFFFFFull) return false;
  out = static_cast<uint32_t>(v);
  return true;
}

bool fail(const char* what, const char* value) {
  fprintf(stderr, "glove_emulator: %s: %s\n%s", what, value ? value : "(missing)", USAGE);
  return false;
}

}  // namespace

bool parseOptions(int argc, char** argv, Options& out) {
  for (int i = 1; i < argc; ++i) {
    const char* arg = argv[i];
    const char* value = i + 1 < argc ? argv[i + 1] : nullptr;
    uint32_t number = 0;
    if (strcmp(arg, "--eeprom-fails") == 0) {
      out.eeprom_fails = true;
      continue;
    }
    if (strcmp(arg, "--help") == 0) {
      fputs(USAGE, stdout);
      exit(0);
    }
    if (!value) return fail("missing value for", arg);
    ++i;
    if (strcmp(arg, "--clock") == 0) {
      if (strcmp(value, "real") == 0) out.clock = ClockMode::REAL;
      else if (strcmp(value, "stepped") == 0) out.clock = ClockMode::STEPPED;
      else return fail("--clock must be real or stepped, not", value);
    } else if (strcmp(arg, "--uart-fd") == 0) {
      if (!parseUint(value, number) || number > 1024) return fail("--uart-fd needs a file descriptor", value);
      out.uart_fd = static_cast<int>(number);
    } else if (strcmp(arg, "--link") == 0) {
      out.link_path = value;
    } else if (strcmp(arg, "--baud") == 0) {
      if (!parseUint(value, number)) return fail("--baud needs a number", value);
      out.baud = number;
    } else if (strcmp(arg, "--start-ms") == 0) {
      if (!parseUint(value, number)) return fail("--start-ms needs a number of milliseconds", value);
      out.start_ms = number;
    } else if (strcmp(arg, "--eeprom") == 0) {
      out.eeprom_path = value;
    } else if (strcmp(arg, "--supply-mv") == 0) {
      if (!parseUint(value, number) || number > 65535) return fail("--supply-mv needs millivolts 0..65535", value);
      out.supply_mv = number;
    } else {
      --i;
      return fail("unknown option", arg);
    }
  }
  return true;
}

}  // namespace emulator
