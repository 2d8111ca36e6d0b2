/// @file
/// Per-motor, per-level PWM duties and the ERM start kick, persisted with a CRC.
#ifndef SWARMTOUCH_GLOVE_CALIBRATION_H
#define SWARMTOUCH_GLOVE_CALIBRATION_H

#include "core/hardware.h"
#include "swarmtouch_protocol.h"

namespace swarmtouch {
namespace glove {

/// Levels that have a duty (all but off).
constexpr uint8_t ACTIVE_LEVELS = proto::LEVEL_COUNT - 1;

/// What the glove uses to turn a level into a PWM duty on each motor.
struct Calibration {
  uint8_t duty[proto::MOTOR_COUNT][ACTIVE_LEVELS];  ///< duty[motor][level - 1]
  uint8_t kick_ms;                                  ///< full-duty start kick per pulse, 0 = off
  proto::CalibrationSource source;                  ///< where these values came from

  Calibration() { setDefaults(); }
  /// The spec's default duties, no kick.
  void setDefaults();
  /// Duty of @p level (0 = off) on @p motor.
  uint8_t dutyFor(uint8_t motor, uint8_t level) const {
    return level == proto::LEVEL_OFF || level >= proto::LEVEL_COUNT ? 0 : duty[motor][level - 1];
  }
};

/// Where the calibration record lives in storage.
constexpr uint16_t CALIBRATION_ADDRESS = 0;
/// Bytes of the stored record: magic (2), layout version (1), duties, kick (1), CRC-16 (2).
constexpr uint8_t CALIBRATION_RECORD_BYTES = 2 + 1 + proto::MOTOR_COUNT * ACTIVE_LEVELS + 1 + 2;

/// Load the calibration from @p storage; on a missing or corrupt record (bad magic, version or
/// CRC) fall back to the defaults. Returns true when the stored record was used.
bool loadCalibration(Storage& storage, Calibration& out);

/// Save @p cal to @p storage and read it back; false when the read-back does not match.
bool saveCalibration(Storage& storage, const Calibration& cal);

}  // namespace glove
}  // namespace swarmtouch

#endif  // SWARMTOUCH_GLOVE_CALIBRATION_H
