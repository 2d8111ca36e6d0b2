/// @file
/// The thin interfaces between the glove's logic and its hardware. The board implements them
/// with PWM, the UART, EEPROM and the ADC; native tests with recorders; the emulator with JSON lines.
#ifndef SWARMTOUCH_GLOVE_HARDWARE_H
#define SWARMTOUCH_GLOVE_HARDWARE_H

#include <stdint.h>

namespace swarmtouch {
namespace glove {

/// Drives the vibration motors.
class MotorOutput {
 public:
  /// Set motor @p motor (0 = thumb .. MOTOR_COUNT-1) to PWM duty @p duty (0 off .. 255 full).
  virtual void setDuty(uint8_t motor, uint8_t duty) = 0;

 protected:
  ~MotorOutput() {}
};

/// Carries reply bytes to the host.
class ByteSink {
 public:
  /// Send @p n bytes; may block until they fit the transmit buffer.
  virtual void write(const uint8_t* data, uint8_t n) = 0;

 protected:
  ~ByteSink() {}
};

/// Measures the glove's own supply voltage (on the UNO: AVcc, against the 1.1 V bandgap).
class SupplySensor {
 public:
  /// The last measured supply in millivolts, 0 when nothing has been measured yet. Must return
  /// at once (the core calls it while answering GetStatus): measure in the background.
  virtual uint16_t supplyMv() = 0;

 protected:
  ~SupplySensor() {}
};

/// The MCU's watchdog timer: it resets the whole MCU unless fed within its timeout, so a main
/// loop that hangs (a stuck peripheral, a bug) cannot leave the motors running. The board's
/// setup() starts it once the motors are off, its loop() feeds it once per pass
/// (core/main_loop.h); after the reset, boot turns every motor off again (Glove::begin).
class Watchdog {
 public:
  /// Start it with a timeout of about @p timeout_ms (the hardware's nearest step below).
  virtual void start(uint16_t timeout_ms) = 0;
  /// Restart its count.
  virtual void feed() = 0;

 protected:
  ~Watchdog() {}
};

/// Persistent storage that survives power-off.
class Storage {
 public:
  /// Read @p n bytes at @p address.
  virtual void read(uint16_t address, uint8_t* data, uint8_t n) = 0;
  /// Write @p n bytes at @p address (on EEPROM this blocks ~3.4 ms per changed byte).
  virtual void write(uint16_t address, const uint8_t* data, uint8_t n) = 0;

 protected:
  ~Storage() {}
};

}  // namespace glove
}  // namespace swarmtouch

#endif  // SWARMTOUCH_GLOVE_HARDWARE_H
