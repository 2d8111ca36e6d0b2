// Custom patterns uploaded by the host, calibration with EEPROM persistence, and the start kick.
#include "support/glove_fixture.h"

using namespace testing;

namespace {

proto::DefinePattern twoStepPattern(uint8_t slot) {
  proto::DefinePattern d;
  memset(&d, 0, sizeof d);
  d.slot = slot;
  d.steps_count = 2;
  const uint8_t first[proto::MOTOR_COUNT] = {proto::LEVEL_HIGH, 0, proto::LEVEL_LOW, 0, proto::LEVEL_MID};
  memcpy(d.steps[0].levels, first, sizeof first);
  d.steps[0].duration_ms = 120;
  d.steps[0].gap_ms = 80;
  d.steps[1].levels[1] = proto::LEVEL_MID;
  d.steps[1].duration_ms = 50;
  d.steps[1].gap_ms = 0;
  return d;
}

proto::SetCalibration calibrationWith(uint8_t base, uint8_t kick_ms, uint8_t save) {
  proto::SetCalibration c;
  for (uint8_t i = 0; i < 15; ++i) c.duty[i] = static_cast<uint8_t>(base + i);
  c.kick_ms = kick_ms;
  c.save = save;
  return c;
}

uint8_t defaultDuty(uint8_t level) { return proto::LEVEL_DEFAULT_DUTY[level]; }

}  // namespace

TEST_CASE("a custom pattern uploaded to a slot plays its steps exactly") {
  GloveFixture g;
  const uint8_t define_seq = g.send(twoStepPattern(1));
  REQUIRE(g.replies.acks.size() == 1);
  CHECK(g.replies.acks[0].seq == define_seq);
  const uint32_t t0 = g.now;
  g.send(play(proto::CUSTOM_PATTERN_BASE + 1, 2));
  g.runFor(1000, 250);
  const std::vector<DutyChange> expected = {
      {t0, 0, defaultDuty(proto::LEVEL_HIGH)},       {t0, 2, defaultDuty(proto::LEVEL_LOW)},
      {t0, 4, defaultDuty(proto::LEVEL_MID)},        {t0 + 120, 0, 0},
      {t0 + 120, 2, 0},                              {t0 + 120, 4, 0},
      {t0 + 200, 1, defaultDuty(proto::LEVEL_MID)},  {t0 + 250, 1, 0},
      {t0 + 250, 0, defaultDuty(proto::LEVEL_HIGH)}, {t0 + 250, 2, defaultDuty(proto::LEVEL_LOW)},
      {t0 + 250, 4, defaultDuty(proto::LEVEL_MID)},  {t0 + 370, 0, 0},
      {t0 + 370, 2, 0},                              {t0 + 370, 4, 0},
      {t0 + 450, 1, defaultDuty(proto::LEVEL_MID)},  {t0 + 500, 1, 0},
  };
  REQUIRE(g.motors.changes.size() == expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    CAPTURE(i);
    CHECK(g.motors.changes[i] == expected[i]);
  }
}

TEST_CASE("custom patterns are refused when the slot is empty or a field is out of range") {
  GloveFixture g;
  g.send(play(proto::CUSTOM_PATTERN_BASE + 2));
  REQUIRE(g.replies.nacks.size() == 1);
  CHECK(g.replies.nacks[0].reason == static_cast<uint8_t>(proto::NackReason::EMPTY_SLOT));

  proto::DefinePattern bad = twoStepPattern(proto::MAX_CUSTOM_PATTERNS);
  g.send(bad);
  bad = twoStepPattern(0);
  bad.steps[1].levels[3] = proto::LEVEL_COUNT;
  g.send(bad);
  bad = twoStepPattern(0);
  bad.steps[0].duration_ms = 0;
  g.send(bad);
  bad = twoStepPattern(0);
  bad.steps_count = 0;
  g.send(bad);
  REQUIRE(g.replies.nacks.size() == 5);
  for (size_t i = 1; i < 5; ++i) CHECK(g.replies.nacks[i].reason == static_cast<uint8_t>(proto::NackReason::BAD_ARGUMENT));

  g.send(play(20));
  CHECK(g.replies.nacks.back().reason == static_cast<uint8_t>(proto::NackReason::UNKNOWN_PATTERN));
  CHECK(g.motors.changes.empty());
  CHECK(g.glove.counters().nacks == 6);
}

TEST_CASE("redefining the slot that is playing stops it first") {
  GloveFixture g;
  g.send(twoStepPattern(0));
  g.send(play(proto::CUSTOM_PATTERN_BASE, 0));
  CHECK(g.glove.player().playing());
  g.send(twoStepPattern(0));
  CHECK_FALSE(g.glove.player().playing());
  CHECK(g.motors.allOff());
  CHECK(g.replies.events.back().kind == static_cast<uint8_t>(proto::EventKind::STOPPED));
}

TEST_CASE("calibration set by the host changes the duty of every level and is reported") {
  GloveFixture g;
  g.send(calibrationWith(10, 0, 0));
  CHECK(g.glove.calibration().source == proto::CalibrationSource::HOST);
  g.send(play(proto::pattern_id::CD));
  // CD step 1: thumb (motor 0) and little (motor 4) at low: duty[motor * 3 + 0].
  REQUIRE(g.motors.changes.size() == 2);
  CHECK(g.motors.changes[0].duty == 10);
  CHECK(g.motors.changes[1].duty == 10 + 12);
  g.send(proto::GetCalibration());
  REQUIRE(g.replies.calibrations.size() == 1);
  CHECK(g.replies.calibrations[0].duty[14] == 24);
  CHECK(g.replies.calibrations[0].source == static_cast<uint8_t>(proto::CalibrationSource::HOST));
}

TEST_CASE("saved calibration survives a power cycle") {
  GloveFixture g;
  g.send(calibrationWith(40, 12, 1));
  REQUIRE(g.replies.acks.size() == 1);
  CHECK(g.glove.calibration().source == proto::CalibrationSource::EEPROM);

  uint32_t now = 5;
  RecordingMotors motors(now);
  Replies replies;
  Glove rebooted(motors, replies, g.storage, g.supply);
  rebooted.begin(now);
  CHECK(rebooted.calibration().source == proto::CalibrationSource::EEPROM);
  CHECK(rebooted.calibration().duty[2][1] == 40 + 7);
  CHECK(rebooted.calibration().kick_ms == 12);
}

TEST_CASE("a corrupt or absent calibration record falls back to the spec's defaults") {
  GloveFixture g;
  CHECK(g.glove.calibration().source == proto::CalibrationSource::DEFAULTS);  // erased EEPROM
  g.send(calibrationWith(40, 0, 1));
  for (uint8_t byte = 0; byte < swarmtouch::glove::CALIBRATION_RECORD_BYTES; ++byte) {
    CAPTURE(static_cast<int>(byte));
    MemoryStorage corrupt = g.storage;
    corrupt.bytes[byte] ^= 0x10;
    uint32_t now = 0;
    RecordingMotors motors(now);
    Replies replies;
    Glove rebooted(motors, replies, corrupt, g.supply);
    rebooted.begin(now);
    CHECK(rebooted.calibration().source == proto::CalibrationSource::DEFAULTS);
    for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m)
      for (uint8_t l = 1; l < proto::LEVEL_COUNT; ++l) CHECK(rebooted.calibration().dutyFor(m, l) == defaultDuty(l));
  }
}

TEST_CASE("a calibration that does not read back from EEPROM is nacked") {
  GloveFixture g;
  g.storage.fail_writes = true;
  g.send(calibrationWith(40, 0, 1));
  REQUIRE(g.replies.nacks.size() == 1);
  CHECK(g.replies.nacks[0].reason == static_cast<uint8_t>(proto::NackReason::STORAGE_FAILED));
  CHECK(g.glove.calibration().source == proto::CalibrationSource::HOST);
}

TEST_CASE("calibration with a kick longer than the spec allows is refused") {
  GloveFixture g;
  g.send(calibrationWith(40, proto::MAX_KICK_MS + 1, 0));
  REQUIRE(g.replies.nacks.size() == 1);
  CHECK(g.replies.nacks[0].reason == static_cast<uint8_t>(proto::NackReason::BAD_ARGUMENT));
  CHECK(g.glove.calibration().source == proto::CalibrationSource::DEFAULTS);
}

TEST_CASE("the start kick drives full duty at pulse onset without lengthening the pulse") {
  GloveFixture g;
  proto::SetCalibration c;
  for (uint8_t i = 0; i < 15; ++i) c.duty[i] = proto::LEVEL_DEFAULT_DUTY[i % 3 + 1];
  c.kick_ms = 20;
  c.save = 0;
  g.send(c);
  const uint32_t t0 = g.now;
  g.send(play(proto::pattern_id::EC));
  g.runFor(400, 250);
  // EC step 1: middle (motor 2) at mid for 300 ms.
  REQUIRE(g.motors.changes.size() >= 3);
  CHECK(g.motors.changes[0] == (DutyChange{t0, 2, 255}));
  CHECK(g.motors.changes[1] == (DutyChange{t0 + 20, 2, defaultDuty(proto::LEVEL_MID)}));
  CHECK(g.motors.changes[2] == (DutyChange{t0 + 300, 2, 0}));
}
