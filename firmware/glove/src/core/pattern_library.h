/// @file
/// Built-in patterns (from the generated tables, in flash) and custom patterns (in RAM),
/// resolved through the calibration into per-motor duties.
#ifndef SWARMTOUCH_GLOVE_PATTERN_LIBRARY_H
#define SWARMTOUCH_GLOVE_PATTERN_LIBRARY_H

#include "core/calibration.h"
#include "swarmtouch_protocol.h"

namespace swarmtouch {
namespace glove {

/// One step ready to play: a duty per motor, on-time, then silence.
struct ResolvedStep {
  uint8_t duty[proto::MOTOR_COUNT];
  uint16_t on_ms;
  uint16_t gap_ms;
};

/// The patterns the glove can play.
class PatternLibrary {
 public:
  explicit PatternLibrary(const Calibration& calibration);

  /// NackReason value why @p pattern cannot be played, or 0 when it can.
  uint8_t check(uint8_t pattern) const;
  /// Number of steps of a playable @p pattern.
  uint8_t stepCount(uint8_t pattern) const;
  /// Step @p index of a playable @p pattern, with the calibrated duties.
  void step(uint8_t pattern, uint8_t index, ResolvedStep& out) const;

  /// Store custom pattern @p slot; returns a NackReason value, or 0 when stored.
  uint8_t define(const proto::DefinePattern& msg);
  /// Forget every custom pattern.
  void clear();

  /// Whether @p pattern is the id of a custom slot.
  static bool isCustom(uint8_t pattern) {
    return pattern >= proto::CUSTOM_PATTERN_BASE &&
           pattern < proto::CUSTOM_PATTERN_BASE + proto::MAX_CUSTOM_PATTERNS;
  }

 private:
  struct Custom {
    uint8_t count;  ///< 0 = slot not defined
    proto::Step steps[proto::MAX_STEPS];
  };
  const Calibration& calibration_;
  Custom custom_[proto::MAX_CUSTOM_PATTERNS];
};

}  // namespace glove
}  // namespace swarmtouch

#endif  // SWARMTOUCH_GLOVE_PATTERN_LIBRARY_H
