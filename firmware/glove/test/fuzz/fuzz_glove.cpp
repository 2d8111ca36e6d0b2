// libFuzzer target: any byte stream, interleaved with any passage of time, through the whole
// glove (frame reader, dispatch, scheduler, calibration). Besides the sanitizers' checks it
// asserts the safety property: once the link has been silent for the watchdog timeout, every
// motor is off. Input bytes are fed in order; 0xF5 followed by n advances the clock n * 7 ms
// (so the fuzzer can reach pattern step boundaries and the watchdog).
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/glove.h"

namespace {

namespace proto = swarmtouch::proto;
using namespace swarmtouch::glove;

struct Motors : MotorOutput {
  uint8_t duty[proto::MOTOR_COUNT];
  void setDuty(uint8_t motor, uint8_t d) override {
    if (motor >= proto::MOTOR_COUNT) abort();
    duty[motor] = d;
  }
};

struct Sink : ByteSink {
  size_t bytes;
  void write(const uint8_t* data, uint8_t n) override {
    if (n > proto::MAX_WIRE_FRAME_BYTES || data[0] != 0 || data[n - 1] != 0) abort();
    bytes += n;
  }
};

struct Eeprom : Storage {
  uint8_t bytes[1024];
  void read(uint16_t address, uint8_t* data, uint8_t n) override {
    if (address + n > sizeof bytes) abort();
    memcpy(data, bytes + address, n);
  }
  void write(uint16_t address, const uint8_t* data, uint8_t n) override {
    if (address + n > sizeof bytes) abort();
    memcpy(bytes + address, data, n);
  }
};

struct Supply : swarmtouch::glove::SupplySensor {
  uint16_t supplyMv() override { return 4900; }
};

const uint8_t TIME_ESCAPE = 0xF5;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Motors motors;
  memset(motors.duty, 0xAA, sizeof motors.duty);
  Sink sink = {};
  Eeprom eeprom;
  memset(eeprom.bytes, 0xFF, sizeof eeprom.bytes);
  Supply supply;
  Glove glove(motors, sink, eeprom, supply);
  // Start near the wraparound so every run also crosses it.
  uint32_t now = 0xFFFFFFFFu - 2000u;
  glove.begin(now);
  for (size_t i = 0; i < size; ++i) {
    if (data[i] == TIME_ESCAPE && i + 1 < size) {
      const uint32_t advance = data[++i] * 7u;
      for (uint32_t t = 0; t < advance; ++t) glove.tick(++now);
      continue;
    }
    glove.onByte(data[i], now);
    glove.tick(now);
  }
  for (uint32_t t = 0; t <= proto::WATCHDOG_TIMEOUT_MS; ++t) glove.tick(++now);
  for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m) {
    if (motors.duty[m] != 0) abort();  // stuck vibrating after the link went silent
  }
  return 0;
}
