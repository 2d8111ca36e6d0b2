#include "core/pattern_library.h"

namespace swarmtouch {
namespace glove {

using proto::NackReason;

PatternLibrary::PatternLibrary(const Calibration& calibration) : calibration_(calibration) { clear(); }

void PatternLibrary::clear() {
  for (uint8_t s = 0; s < proto::MAX_CUSTOM_PATTERNS; ++s) custom_[s].count = 0;
}

uint8_t PatternLibrary::check(uint8_t pattern) const {
  if (isCustom(pattern)) {
    return custom_[pattern - proto::CUSTOM_PATTERN_BASE].count == 0 ? static_cast<uint8_t>(NackReason::EMPTY_SLOT) : 0;
  }
  proto::BuiltinPattern builtin;
  return proto::builtin_pattern(pattern, builtin) ? 0 : static_cast<uint8_t>(NackReason::UNKNOWN_PATTERN);
}

uint8_t PatternLibrary::stepCount(uint8_t pattern) const {
  if (isCustom(pattern)) return custom_[pattern - proto::CUSTOM_PATTERN_BASE].count;
  proto::BuiltinPattern builtin;
  return proto::builtin_pattern(pattern, builtin) ? builtin.step_count : 0;
}

void PatternLibrary::step(uint8_t pattern, uint8_t index, ResolvedStep& out) const {
  proto::Step s;
  if (isCustom(pattern)) {
    s = custom_[pattern - proto::CUSTOM_PATTERN_BASE].steps[index];
  } else {
    proto::BuiltinPattern builtin;
    proto::builtin_pattern(pattern, builtin);
    proto::builtin_step(static_cast<uint8_t>(builtin.first_step + index), s);
  }
  for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m) out.duty[m] = calibration_.dutyFor(m, s.levels[m]);
  out.on_ms = s.duration_ms;
  out.gap_ms = s.gap_ms;
}

uint8_t PatternLibrary::define(const proto::DefinePattern& msg) {
  if (msg.slot >= proto::MAX_CUSTOM_PATTERNS || msg.steps_count == 0) return static_cast<uint8_t>(NackReason::BAD_ARGUMENT);
  for (uint8_t i = 0; i < msg.steps_count; ++i) {
    const proto::Step& s = msg.steps[i];
    if (s.duration_ms == 0) return static_cast<uint8_t>(NackReason::BAD_ARGUMENT);
    for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m) {
      if (s.levels[m] >= proto::LEVEL_COUNT) return static_cast<uint8_t>(NackReason::BAD_ARGUMENT);
    }
  }
  Custom& slot = custom_[msg.slot];
  for (uint8_t i = 0; i < msg.steps_count; ++i) slot.steps[i] = msg.steps[i];
  slot.count = msg.steps_count;
  return 0;
}

}  // namespace glove
}  // namespace swarmtouch
