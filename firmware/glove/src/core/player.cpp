#include "core/player.h"

#include <string.h>

namespace swarmtouch {
namespace glove {

namespace {
const uint8_t ALL_OFF[proto::MOTOR_COUNT] = {0};
}

Player::Player(MotorOutput& motors, const PatternLibrary& library)
    : motors_(motors),
      library_(library),
      phase_start_ms_(0),
      phase_ms_(0),
      phase_(Phase::GAP),
      playing_(false),
      loop_(false),
      pattern_(proto::pattern_id::NONE),
      priority_(0),
      kick_ms_(0),
      step_index_(0),
      step_count_(0),
      repeats_left_(0) {
  memset(&step_, 0, sizeof step_);
  // Unknown state at power-up: force every motor off once.
  for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m) {
    duty_out_[m] = 0;
    motors_.setDuty(m, 0);
  }
}

void Player::start(uint8_t pattern, uint8_t repeat, uint8_t priority, uint8_t kick_ms, uint32_t now_ms) {
  playing_ = true;
  pattern_ = pattern;
  priority_ = priority;
  kick_ms_ = kick_ms;
  loop_ = repeat == 0;
  repeats_left_ = loop_ ? 0 : static_cast<uint8_t>(repeat - 1);
  step_count_ = library_.stepCount(pattern);
  phase_start_ms_ = now_ms;
  enterStep(0);
}

void Player::startRaw(uint8_t motor, uint8_t duty, uint16_t duration_ms, uint8_t priority, uint32_t now_ms) {
  playing_ = true;
  pattern_ = proto::pattern_id::TEST_MOTOR;
  priority_ = priority;
  kick_ms_ = 0;
  loop_ = false;
  repeats_left_ = 0;
  step_count_ = 1;
  step_index_ = 0;
  memset(&step_, 0, sizeof step_);
  step_.duty[motor] = duty;
  step_.on_ms = duration_ms;
  phase_start_ms_ = now_ms;
  enterPhase(Phase::ON);
}

void Player::stop() {
  playing_ = false;
  output(ALL_OFF);
}

void Player::enterStep(uint8_t index) {
  step_index_ = index;
  library_.step(pattern_, index, step_);
  // A zero-length kick would still flash full duty for an instant: skip the phase instead.
  enterPhase(kick_ms_ ? Phase::KICK : Phase::ON);
}

void Player::enterPhase(Phase phase) {
  phase_ = phase;
  const uint8_t kick = kick_ms_ < step_.on_ms ? kick_ms_ : static_cast<uint8_t>(step_.on_ms);
  switch (phase) {
    case Phase::KICK: {
      // ERMs take tens of ms to spin up: start every active motor at full duty.
      uint8_t full[proto::MOTOR_COUNT];
      for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m) full[m] = step_.duty[m] ? 255 : 0;
      phase_ms_ = kick;
      output(full);
      break;
    }
    case Phase::ON:
      phase_ms_ = static_cast<uint16_t>(step_.on_ms - kick);
      output(step_.duty);
      break;
    case Phase::GAP:
      phase_ms_ = step_.gap_ms;
      output(ALL_OFF);
      break;
  }
}

bool Player::advance() {
  switch (phase_) {
    case Phase::KICK:
      enterPhase(Phase::ON);
      return true;
    case Phase::ON:
      enterPhase(Phase::GAP);
      return true;
    case Phase::GAP:
      break;
  }
  if (step_index_ + 1 < step_count_) {
    enterStep(static_cast<uint8_t>(step_index_ + 1));
    return true;
  }
  if (loop_ || repeats_left_ > 0) {
    if (!loop_) --repeats_left_;
    enterStep(0);
    return true;
  }
  return false;
}

bool Player::tick(uint32_t now_ms) {
  // Zero-length phases (no kick, no gap) are passed through in the same tick.
  while (playing_ && static_cast<uint32_t>(now_ms - phase_start_ms_) >= phase_ms_) {
    phase_start_ms_ += phase_ms_;
    if (!advance()) {
      stop();
      return true;
    }
  }
  return false;
}

void Player::output(const uint8_t* duty) {
  for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m) {
    if (duty_out_[m] != duty[m]) {
      duty_out_[m] = duty[m];
      motors_.setDuty(m, duty[m]);
    }
  }
}

}  // namespace glove
}  // namespace swarmtouch
