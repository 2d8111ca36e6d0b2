/// @file
/// Command-line options of the glove emulator.
#ifndef SWARMTOUCH_GLOVE_EMULATOR_OPTIONS_H
#define SWARMTOUCH_GLOVE_EMULATOR_OPTIONS_H

#include <stdint.h>

#include <string>

namespace emulator {

/// How the glove's millisecond clock advances.
enum class ClockMode { REAL, STEPPED };

/// Everything the command line can set.
struct Options {
  ClockMode clock = ClockMode::REAL;
  int uart_fd = -1;           ///< inherited fd for the UART; -1 = create a pty
  std::string link_path;      ///< symlink to the pty slave (a stable port name), optional
  uint32_t baud = 0;          ///< pace UART bytes at this rate (8N1); 0 = as fast as the pty
  uint32_t start_ms = 0;      ///< the glove clock at start (tests use it to cross 2^32)
  std::string eeprom_path;    ///< file backing the 1 KB EEPROM; empty = erased RAM
  bool eeprom_fails = false;  ///< drop every EEPROM write (a worn-out cell)
  uint32_t supply_mv = 5000;  ///< the supply the glove reports in Status (`supply MV` changes it)
};

/// Parse argv; on a bad argument print usage to stderr and return false.
bool parseOptions(int argc, char** argv, Options& out);

}  // namespace emulator

#endif  // SWARMTOUCH_GLOVE_EMULATOR_OPTIONS_H
