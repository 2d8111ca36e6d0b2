// Board glue for the Arduino UNO: UART, PWM on the spec's pins, a millisecond clock, EEPROM and
// the supply measurement (ADC).
// Everything else lives in core/, which never touches the hardware.
#include <Arduino.h>
#include <avr/eeprom.h>
#include <avr/wdt.h>

#include "core/glove.h"
#include "core/main_loop.h"

namespace {

using swarmtouch::glove::ByteSink;
using swarmtouch::glove::Glove;
using swarmtouch::glove::MotorOutput;
using swarmtouch::glove::Storage;
using swarmtouch::glove::SupplySensor;
using swarmtouch::glove::Watchdog;
namespace proto = swarmtouch::proto;

// Why the MCU last reset (MCUSR: power-on, external, brown-out, watchdog), kept before anything
// runs. After a watchdog reset the ATmega328P keeps its watchdog running at the shortest timeout
// (15 ms) until WDRF is cleared: without this the board would reset again before setup() ends
// (datasheet 10.9.2; avr-libc's <avr/wdt.h> recipe). Optiboot does the same, a bare chip does not.
uint8_t reset_flags __attribute__((section(".noinit")));
void keepResetCause() __attribute__((naked, used, section(".init3")));
void keepResetCause() {
  reset_flags = MCUSR;
  MCUSR = 0;
  wdt_disable();
}

// The AVR watchdog in system-reset mode: the step at or below the timeout (15 ms .. 8 s).
class AvrWatchdog final : public Watchdog {
 public:
  void start(uint16_t timeout_ms) override {
    uint8_t step = WDTO_15MS;
    for (uint16_t ms = 30; step < WDTO_8S && ms <= timeout_ms; ms = static_cast<uint16_t>(ms * 2)) ++step;
    wdt_enable(step);
  }
  void feed() override { wdt_reset(); }
};

uint32_t nowMs();

class PwmMotors : public MotorOutput {
 public:
  // analogWrite turns 0 and 255 into plain LOW/HIGH, anything else into the timer's PWM.
  void setDuty(uint8_t motor, uint8_t duty) override { analogWrite(proto::MOTOR_PINS[motor], duty); }
};

class SerialSink : public ByteSink {
 public:
  void write(const uint8_t* data, uint8_t n) override { Serial.write(data, n); }
};

class EepromStorage : public Storage {
 public:
  void read(uint16_t address, uint8_t* data, uint8_t n) override {
    eeprom_read_block(data, reinterpret_cast<const void*>(address), n);
  }
  // update, not write: unchanged bytes are not rewritten, sparing EEPROM wear and time.
  void write(uint16_t address, const uint8_t* data, uint8_t n) override {
    eeprom_update_block(data, reinterpret_cast<void*>(address), n);
  }
};

// AVcc measured against the internal 1.1 V bandgap: with AVcc as the ADC's reference and the
// bandgap as its input, ADC = 1100 mV * 1024 / AVcc, so AVcc = 1126400 / ADC. The ADC runs free
// (a conversion every 104 us at Arduino's 125 kHz ADC clock, no interrupt), so loop() and
// Glove::tick pay nothing; the division runs only when GetStatus asks. A first reading polled
// inside loop() cost 20 cycles per pass and a 600-cycle division once a second
// (bench/bench_glove_firmware.py); this costs none. The bandgap settles within about 1 ms of
// being selected, and the ADC reads 0 (= not measured) until its first conversion. Its
// tolerance (1.0-1.2 V from chip to chip, datasheet 28.8) bounds the absolute accuracy to about
// +-9 % unless calibrated; a drop (a sagging battery) shows well.
class BandgapSupply : public SupplySensor {
 public:
  void begin() {
    ADMUX = _BV(REFS0) | _BV(MUX3) | _BV(MUX2) | _BV(MUX1);  // reference AVcc, input VBG (1110)
    ADCSRB = 0;                                               // auto-trigger source: free running
    ADCSRA = _BV(ADEN) | _BV(ADSC) | _BV(ADATE) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);  // clk/128
  }
  uint16_t supplyMv() override {
    const uint16_t adc = ADC;  // ADCL then ADCH: the pair is from one conversion
    return adc != 0 ? static_cast<uint16_t>((BANDGAP_X1024 + adc / 2) / adc) : 0;
  }

 private:
  static constexpr uint32_t BANDGAP_X1024 = 1100UL * 1024UL;
};

PwmMotors motors;
SerialSink sink;
EepromStorage storage;
BandgapSupply supply;
Glove glove(motors, sink, storage, supply);
AvrWatchdog watchdog;

// Arduino's init() leaves Timer1 and Timer2 in phase-correct PWM (~490 Hz) and Timer0 in fast
// PWM (~977 Hz, also millis()). Put Timer1 and Timer2 in 8-bit fast PWM with the same /64
// prescaler so every motor gets the same carrier, and because simavr does not model
// phase-correct PWM.
void useFastPwmEverywhere() {
  TCCR1A = _BV(WGM10);                         // fast PWM 8-bit (mode 5) with WGM12 below
  TCCR1B = _BV(WGM12) | _BV(CS11) | _BV(CS10);  // clk/64
  TCCR2A = _BV(WGM21) | _BV(WGM20);            // fast PWM (mode 3)
  TCCR2B = _BV(CS22);                          // clk/64 (Timer2's prescaler bits differ)
}

// millis() advances once per Timer0 overflow (1.024 ms) and catches up the lost 24 us only
// every ~42 ms, so it lags true time by 0-2 ms: enough to put pattern edges 1.4 ms off. Count
// true milliseconds from micros() deltas instead (unsigned differences: wrap-safe, as long as
// loop() runs at least every 71 minutes).
uint32_t true_ms = 0;
uint32_t last_us = 0;
uint16_t leftover_us = 0;

uint32_t nowMs() {
  const uint32_t us = micros();
  uint32_t delta = (us - last_us) + leftover_us;
  last_us = us;
  while (delta >= 1000) {
    delta -= 1000;
    ++true_ms;
  }
  leftover_us = static_cast<uint16_t>(delta);
  return true_ms;
}

}  // namespace

void setup() {
  for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m) {
    digitalWrite(proto::MOTOR_PINS[m], LOW);
    pinMode(proto::MOTOR_PINS[m], OUTPUT);
  }
  useFastPwmEverywhere();
  Serial.begin(proto::UART_BAUD);
  last_us = micros();
  supply.begin();
  swarmtouch::glove::bootGlove(glove, nowMs, watchdog);
}

void loop() {
#ifdef SWARMTOUCH_TEST_HANG_AT_MS
  // Test builds only (tests/simavr/test_mcu_watchdog.py): this loop hangs once, that long after
  // a start that was not a watchdog reset, with whatever the motors were doing still on.
  if (!(reset_flags & _BV(WDRF)) && true_ms >= SWARMTOUCH_TEST_HANG_AT_MS) {
    for (;;) __asm__ __volatile__("");
  }
#endif
  swarmtouch::glove::loopPass(glove, Serial, nowMs, watchdog);
}
