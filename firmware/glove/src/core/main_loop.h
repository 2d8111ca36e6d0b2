/// @file
/// What the board's setup() and loop() do, over the hardware interfaces: boot with the motors
/// off and then start the MCU watchdog; each pass, every received byte, one tick, then feed it.
/// Templates over the board's concrete types, so the UNO pays no virtual call on the tick path;
/// native tests run them on a simulated clock with a simulated watchdog.
#ifndef SWARMTOUCH_GLOVE_MAIN_LOOP_H
#define SWARMTOUCH_GLOVE_MAIN_LOOP_H

#include <stdint.h>

#include "core/glove.h"
#include "core/hardware.h"

namespace swarmtouch {
namespace glove {

/// The MCU watchdog's timeout [ms]. The longest pass that is not a hang is a calibration save:
/// ~21 EEPROM bytes at 3.4 ms, ~70 ms; 250 ms (an AVR step) is 3.5 times that, and a hang stops
/// the motors within it plus the boot, well inside the link watchdog's 1 s.
static const uint16_t MCU_WATCHDOG_TIMEOUT_MS = 250;

/// setup(): load the calibration, turn every motor off and announce the start (Glove::begin),
/// then start the watchdog. @p clock() gives milliseconds since boot.
template <class Clock, class Dog>
void bootGlove(Glove& glove, Clock& clock, Dog& watchdog) {
  glove.begin(clock());
  watchdog.start(MCU_WATCHDOG_TIMEOUT_MS);
}

/// One pass of loop(): every byte @p input has (``available()``, ``read()``), one tick, then
/// the watchdog is fed. A pass that never ends never feeds it: the MCU resets.
template <class Input, class Clock, class Dog>
void loopPass(Glove& glove, Input& input, Clock& clock, Dog& watchdog) {
  while (input.available() > 0) glove.onByte(static_cast<uint8_t>(input.read()), clock());
  glove.tick(clock());
  watchdog.feed();
}

}  // namespace glove
}  // namespace swarmtouch

#endif  // SWARMTOUCH_GLOVE_MAIN_LOOP_H
