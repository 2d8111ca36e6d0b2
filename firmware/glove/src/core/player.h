/// @file
/// The pattern player: a pure state machine over the time it is given (never reads a clock).
#ifndef SWARMTOUCH_GLOVE_PLAYER_H
#define SWARMTOUCH_GLOVE_PLAYER_H

#include "core/hardware.h"
#include "core/pattern_library.h"

namespace swarmtouch {
namespace glove {

/// Plays one pattern at a time on the motors: each step's optional start kick, its on-time and
/// its gap, then the next step; repeats or loops. Phase boundaries are kept on an absolute
/// timeline (start + sum of phase lengths), so a late tick never accumulates drift, and all
/// time arithmetic is unsigned difference, correct across the 2^32 ms wraparound.
class Player {
 public:
  Player(MotorOutput& motors, const PatternLibrary& library);

  /// Play library @p pattern @p repeat times (0 = loop) from @p now_ms; the caller has checked it.
  void start(uint8_t pattern, uint8_t repeat, uint8_t priority, uint8_t kick_ms, uint32_t now_ms);
  /// Drive one motor at a raw duty for @p duration_ms (calibration); reported as TEST_MOTOR.
  void startRaw(uint8_t motor, uint8_t duty, uint16_t duration_ms, uint8_t priority, uint32_t now_ms);
  /// Stop and turn every motor off.
  void stop();
  /// Advance to @p now_ms; returns true when the pattern finished all its repeats at this tick.
  bool tick(uint32_t now_ms);

  bool playing() const { return playing_; }
  /// Pattern playing (pattern_id::NONE when idle).
  uint8_t pattern() const { return playing_ ? pattern_ : proto::pattern_id::NONE; }
  uint8_t priority() const { return playing_ ? priority_ : 0; }

 private:
  enum class Phase : uint8_t { KICK, ON, GAP };

  void enterStep(uint8_t index);
  void enterPhase(Phase phase);
  bool advance();  // next phase; false when the pattern is over
  void output(const uint8_t* duty);

  MotorOutput& motors_;
  const PatternLibrary& library_;
  ResolvedStep step_;
  uint8_t duty_out_[proto::MOTOR_COUNT];  // what the motors were last set to
  uint32_t phase_start_ms_;
  uint16_t phase_ms_;
  Phase phase_;
  bool playing_;
  bool loop_;
  uint8_t pattern_;
  uint8_t priority_;
  uint8_t kick_ms_;
  uint8_t step_index_;
  uint8_t step_count_;
  uint8_t repeats_left_;
};

}  // namespace glove
}  // namespace swarmtouch

#endif  // SWARMTOUCH_GLOVE_PLAYER_H
