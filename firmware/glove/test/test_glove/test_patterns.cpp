// The pattern player through the whole glove: exact duty timelines on a simulated clock.
#include "../doctest_main.h"
#include "support/glove_fixture.h"

using namespace testing;

namespace {

const uint32_t HEARTBEAT_MS = 250;

std::vector<DutyChange> changesSince(const RecordingMotors& motors, size_t from) {
  return std::vector<DutyChange>(motors.changes.begin() + static_cast<long>(from), motors.changes.end());
}

uint32_t patternLengthMs(uint8_t pattern) {
  proto::BuiltinPattern p;
  REQUIRE(proto::builtin_pattern(pattern, p));
  uint32_t total = 0;
  for (uint8_t k = 0; k < p.step_count; ++k) {
    proto::Step s;
    proto::builtin_step(static_cast<uint8_t>(p.first_step + k), s);
    total += s.duration_ms + s.gap_ms;
  }
  return total;
}

void checkBuiltinTimeline(uint8_t pattern) {
  GloveFixture g;
  const uint32_t t0 = g.now;
  g.send(play(pattern));
  g.runFor(patternLengthMs(pattern) + 100, HEARTBEAT_MS);
  const std::vector<DutyChange> expected = expectedTimeline(pattern, t0);
  REQUIRE(g.motors.changes.size() == expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    CAPTURE(i);
    CHECK(g.motors.changes[i].t_ms == expected[i].t_ms);
    CHECK(g.motors.changes[i].motor == expected[i].motor);
    CHECK(g.motors.changes[i].duty == expected[i].duty);
  }
  CHECK(g.motors.allOff());
  REQUIRE(g.replies.events.size() == 2);
  CHECK(g.replies.events[0].kind == static_cast<uint8_t>(proto::EventKind::STARTED));
  CHECK(g.replies.events[1].kind == static_cast<uint8_t>(proto::EventKind::FINISHED));
  CHECK(g.replies.events[1].uptime_ms == t0 + patternLengthMs(pattern));
}

}  // namespace

TEST_CASE("built-in CD plays the spec's timeline to the millisecond") { checkBuiltinTimeline(proto::pattern_id::CD); }
TEST_CASE("built-in CI plays the spec's timeline to the millisecond") { checkBuiltinTimeline(proto::pattern_id::CI); }
TEST_CASE("built-in CC plays the spec's timeline to the millisecond") { checkBuiltinTimeline(proto::pattern_id::CC); }
TEST_CASE("built-in ED plays the spec's timeline to the millisecond") { checkBuiltinTimeline(proto::pattern_id::ED); }
TEST_CASE("built-in EI plays the spec's timeline to the millisecond") { checkBuiltinTimeline(proto::pattern_id::EI); }
TEST_CASE("built-in EC plays the spec's timeline to the millisecond") { checkBuiltinTimeline(proto::pattern_id::EC); }
TEST_CASE("built-in CL plays the spec's timeline to the millisecond") { checkBuiltinTimeline(proto::pattern_id::CL); }
TEST_CASE("built-in ER plays the spec's timeline to the millisecond") { checkBuiltinTimeline(proto::pattern_id::ER); }

// Pins the paper's Table/Fig. 10 values (and the side patterns), so an edit of the spec cannot
// silently change them.
TEST_CASE("built-in tables are the paper's patterns") {
  struct PaperStep {
    uint8_t fingers[2];  // finger numbers 1..5, 0 = unused
    uint8_t level;
  };
  const uint8_t L = proto::LEVEL_LOW, M = proto::LEVEL_MID, H = proto::LEVEL_HIGH;
  const struct {
    uint8_t id;
    PaperStep steps[3];
  } paper[] = {
      {proto::pattern_id::CD, {{{1, 5}, L}, {{2, 4}, M}, {{3, 0}, H}}},
      {proto::pattern_id::CI, {{{1, 5}, H}, {{2, 4}, M}, {{3, 0}, L}}},
      {proto::pattern_id::CC, {{{1, 5}, M}, {{2, 4}, M}, {{3, 0}, M}}},
      {proto::pattern_id::ED, {{{3, 0}, H}, {{2, 4}, M}, {{1, 5}, L}}},
      {proto::pattern_id::EI, {{{3, 0}, L}, {{2, 4}, M}, {{1, 5}, H}}},
      {proto::pattern_id::EC, {{{3, 0}, M}, {{2, 4}, M}, {{1, 5}, M}}},
      // The obstacle side patterns (issue 18): left on thumb and index, right on ring and little.
      {proto::pattern_id::CL, {{{1, 0}, M}, {{2, 0}, M}, {{3, 0}, M}}},
      {proto::pattern_id::CR, {{{5, 0}, M}, {{4, 0}, M}, {{3, 0}, M}}},
      {proto::pattern_id::EL, {{{3, 0}, M}, {{2, 0}, M}, {{1, 0}, M}}},
      {proto::pattern_id::ER, {{{3, 0}, M}, {{4, 0}, M}, {{5, 0}, M}}},
  };
  CHECK(proto::BUILTIN_PATTERN_COUNT == 10);
  for (const auto& expected : paper) {
    CAPTURE(static_cast<int>(expected.id));
    proto::BuiltinPattern p;
    REQUIRE(proto::builtin_pattern(expected.id, p));
    REQUIRE(p.step_count == 3);
    for (uint8_t k = 0; k < 3; ++k) {
      proto::Step s;
      proto::builtin_step(static_cast<uint8_t>(p.first_step + k), s);
      const PaperStep& e = expected.steps[k];
      for (uint8_t finger = 1; finger <= 5; ++finger) {
        const bool on = finger == e.fingers[0] || finger == e.fingers[1];
        CHECK(s.levels[finger - 1] == (on ? e.level : proto::LEVEL_OFF));
      }
      CHECK(s.duration_ms == (e.level == L ? 200 : 300));  // 200 ms at low, 300 ms at mid and high
      CHECK(s.gap_ms == 600);                              // 600 ms between stimulus waves
    }
  }
  CHECK(proto::LEVEL_FREQUENCY_HZ[L] == 150);
  CHECK(proto::LEVEL_FREQUENCY_HZ[M] == 200);
  CHECK(proto::LEVEL_FREQUENCY_HZ[H] == 250);
}

TEST_CASE("extended pattern starts at the middle finger and contracted at the outer fingers") {
  GloveFixture g;
  g.send(play(proto::pattern_id::EC));
  REQUIRE(g.motors.changes.size() == 1);
  CHECK(g.motors.changes[0].motor == 2);
  g.send(play(proto::pattern_id::CC));
  const std::vector<DutyChange> c = changesSince(g.motors, 1);
  REQUIRE(c.size() == 3);  // middle off, thumb and little on
  CHECK(c[0].motor == 0);
  CHECK(c[1].motor == 2);
  CHECK(c[1].duty == 0);
  CHECK(c[2].motor == 4);
}

TEST_CASE("repeat plays a pattern exactly N times then reports finished") {
  GloveFixture g;
  const uint32_t t0 = g.now;
  g.send(play(proto::pattern_id::ED, 3));
  g.runFor(3 * patternLengthMs(proto::pattern_id::ED) + 500, HEARTBEAT_MS);
  const std::vector<DutyChange> expected = expectedTimeline(proto::pattern_id::ED, t0, 3);
  REQUIRE(g.motors.changes.size() == expected.size());
  for (size_t i = 0; i < expected.size(); ++i) CHECK(g.motors.changes[i] == expected[i]);
  REQUIRE(g.replies.events.size() == 2);
  CHECK(g.replies.events[1].kind == static_cast<uint8_t>(proto::EventKind::FINISHED));
  CHECK(g.replies.events[1].uptime_ms == t0 + 3 * patternLengthMs(proto::pattern_id::ED));
}

TEST_CASE("repeat zero loops until stopped and stop turns every motor off at once") {
  GloveFixture g;
  const uint32_t t0 = g.now;
  g.send(play(proto::pattern_id::CI, 0));
  const uint32_t length = patternLengthMs(proto::pattern_id::CI);
  g.runFor(4 * length + 100, HEARTBEAT_MS);  // 100 ms into the fifth wave: thumb and little on
  CHECK(!g.motors.allOff());
  const std::vector<DutyChange> expected = expectedTimeline(proto::pattern_id::CI, t0, 5);
  for (size_t i = 0; i < g.motors.changes.size(); ++i) CHECK(g.motors.changes[i] == expected[i]);
  const uint8_t stop_seq = g.send(proto::Stop());
  CHECK(g.motors.allOff());
  CHECK(g.motors.changes.back().t_ms == g.now);
  REQUIRE(!g.replies.acks.empty());
  CHECK(g.replies.acks.back().seq == stop_seq);
  CHECK(g.replies.events.back().kind == static_cast<uint8_t>(proto::EventKind::STOPPED));
  const size_t n = g.motors.changes.size();
  g.runFor(3000, HEARTBEAT_MS);
  CHECK(g.motors.changes.size() == n);
}

TEST_CASE("equal or higher priority preempts and lower priority is refused with a nack") {
  GloveFixture g;
  g.send(play(proto::pattern_id::CD, 1, 5));
  g.runFor(100, HEARTBEAT_MS);
  const uint8_t low = g.send(play(proto::pattern_id::EI, 1, 4));
  REQUIRE(g.replies.nacks.size() == 1);
  CHECK(g.replies.nacks[0].seq == low);
  CHECK(g.replies.nacks[0].reason == static_cast<uint8_t>(proto::NackReason::LOWER_PRIORITY));
  CHECK(g.glove.player().pattern() == proto::pattern_id::CD);

  g.runFor(50, HEARTBEAT_MS);  // 150 ms into CD's first 200 ms step
  const size_t before = g.motors.changes.size();
  const uint32_t t_equal = g.now;
  g.send(play(proto::pattern_id::EI, 1, 5));
  CHECK(g.glove.player().pattern() == proto::pattern_id::EI);
  // CD's thumb and little stop, EI's middle starts, all at the moment of the command.
  const std::vector<DutyChange> c = changesSince(g.motors, before);
  REQUIRE(c.size() == 3);
  for (const DutyChange& d : c) CHECK(d.t_ms == t_equal);
  CHECK(c[1] == (DutyChange{t_equal, 2, proto::LEVEL_DEFAULT_DUTY[proto::LEVEL_LOW]}));
  bool preempted = false;
  for (const proto::Event& e : g.replies.events)
    preempted |= e.kind == static_cast<uint8_t>(proto::EventKind::PREEMPTED) && e.pattern == proto::pattern_id::CD;
  CHECK(preempted);

  g.send(play(proto::pattern_id::CC, 1, 200));
  CHECK(g.glove.player().pattern() == proto::pattern_id::CC);
  CHECK(g.glove.player().priority() == 200);
}

TEST_CASE("play NONE stops like Stop but respects priority") {
  GloveFixture g;
  g.send(play(proto::pattern_id::CD, 0, 9));
  g.send(play(proto::pattern_id::NONE, 1, 3));
  CHECK(g.glove.player().playing());
  CHECK(g.replies.nacks.size() == 1);
  g.send(play(proto::pattern_id::NONE, 1, 9));
  CHECK_FALSE(g.glove.player().playing());
  CHECK(g.motors.allOff());
}

TEST_CASE("late ticks never accumulate drift on the absolute timeline") {
  GloveFixture g;
  const uint32_t t0 = g.now;
  g.send(play(proto::pattern_id::EI, 2));
  g.runFor(2 * patternLengthMs(proto::pattern_id::EI) + 50, HEARTBEAT_MS, 7);
  const std::vector<DutyChange> expected = expectedTimeline(proto::pattern_id::EI, t0, 2);
  REQUIRE(g.motors.changes.size() == expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    // Each edge lands on the first tick at or after its exact time: less than one tick late.
    CHECK(g.motors.changes[i].t_ms >= expected[i].t_ms);
    CHECK(g.motors.changes[i].t_ms < expected[i].t_ms + 7);
    CHECK(g.motors.changes[i].duty == expected[i].duty);
  }
}

TEST_CASE("a pattern plays correctly across the 2^32 millisecond wraparound") {
  const uint32_t t0 = 0xFFFFFFFFu - 1500u;
  GloveFixture g(t0);
  g.send(play(proto::pattern_id::CD, 2));
  g.runFor(2 * patternLengthMs(proto::pattern_id::CD) + 100, HEARTBEAT_MS);
  const std::vector<DutyChange> expected = expectedTimeline(proto::pattern_id::CD, t0, 2);  // wraps too
  REQUIRE(g.motors.changes.size() == expected.size());
  for (size_t i = 0; i < expected.size(); ++i) CHECK(g.motors.changes[i] == expected[i]);
  CHECK(g.motors.allOff());
  CHECK(g.replies.events.back().kind == static_cast<uint8_t>(proto::EventKind::FINISHED));
}

TEST_CASE("test motor drives one motor at a raw duty for its duration") {
  GloveFixture g;
  proto::TestMotor t;
  t.motor = 3;
  t.duty = 99;
  t.duration_ms = 150;
  t.priority = 0;
  const uint32_t t0 = g.now;
  g.send(t);
  CHECK(g.glove.player().pattern() == proto::pattern_id::TEST_MOTOR);
  g.runFor(400, HEARTBEAT_MS);
  REQUIRE(g.motors.changes.size() == 2);
  CHECK(g.motors.changes[0] == (DutyChange{t0, 3, 99}));
  CHECK(g.motors.changes[1] == (DutyChange{t0 + 150, 3, 0}));
  t.motor = proto::MOTOR_COUNT;
  g.send(t);
  REQUIRE(g.replies.nacks.size() == 1);
  CHECK(g.replies.nacks[0].reason == static_cast<uint8_t>(proto::NackReason::BAD_ARGUMENT));
}
