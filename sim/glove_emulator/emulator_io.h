/// @file
/// The emulator's side of the firmware's hardware contract: motors that print JSON lines, and
/// an EEPROM that is RAM or a file. Every stdout line is one JSON object with a "type".
#ifndef SWARMTOUCH_GLOVE_EMULATOR_EMULATOR_IO_H
#define SWARMTOUCH_GLOVE_EMULATOR_EMULATOR_IO_H

#include <stdint.h>

#include <string>

#include "core/glove.h"

namespace emulator {

/// The time of the event being processed: the glove clock and the host's CLOCK_MONOTONIC
/// (the clock Python's time.monotonic() reads, so a host can measure latency against it).
struct Now {
  uint32_t glove_ms = 0;
  uint64_t mono_us = 0;
};

/// CLOCK_MONOTONIC in microseconds.
uint64_t monotonicUs();

/// Prints every duty change as {"type":"motor","t_ms":..,"mono_s":..,"motor":..,"duty":..}.
class JsonMotors : public swarmtouch::glove::MotorOutput {
 public:
  explicit JsonMotors(const Now& now) : now_(now) {}
  void setDuty(uint8_t motor, uint8_t duty) override;

 private:
  const Now& now_;
};

/// 1 KB of EEPROM, erased (0xFF) or loaded from a file that every write updates.
class EmulatedEeprom : public swarmtouch::glove::Storage {
 public:
  /// Load @p path (missing = erased); returns false with a message when it cannot be used.
  bool open(const std::string& path, bool fail_writes, std::string& error);
  void read(uint16_t address, uint8_t* data, uint8_t n) override;
  void write(uint16_t address, const uint8_t* data, uint8_t n) override;

 private:
  static constexpr uint16_t SIZE_BYTES = 1024;
  uint8_t bytes_[SIZE_BYTES];
  std::string path_;
  bool fail_writes_ = false;
};

/// A supply voltage that the control input sets (`supply MV`), as the glove would measure it.
class EmulatedSupply : public swarmtouch::glove::SupplySensor {
 public:
  uint16_t supplyMv() override { return mv; }
  uint16_t mv = 5000;
};

/// {"type":"ready",...}: the port to open and what is running.
void printReady(const std::string& port, bool stepped, uint32_t baud, const Now& now);
/// {"type":"time","t_ms":..}
void printTime(const Now& now);
/// {"type":"reset","t_ms":..}: the answer to `reset` (the core was started again, as at power-up).
void printReset(const Now& now);
/// {"type":"supply","mv":..}: the answer to `supply MV`.
void printSupply(uint16_t mv);
/// {"type":"counters",...}: the glove's frame counters and what is playing.
void printCounters(const swarmtouch::glove::Glove& glove, uint64_t tx_overflow_bytes, const Now& now);
/// {"type":"error","message":".."}
void printError(const std::string& message);

}  // namespace emulator

#endif  // SWARMTOUCH_GLOVE_EMULATOR_EMULATOR_IO_H
