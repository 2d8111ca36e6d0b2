/// @file
/// Test doubles and a fixture for driving the glove core with a simulated millisecond clock.
#ifndef SWARMTOUCH_TEST_GLOVE_FIXTURE_H
#define SWARMTOUCH_TEST_GLOVE_FIXTURE_H

#include <stdint.h>
#include <string.h>

#include <doctest.h>

#include <vector>

#include "core/glove.h"
#include "swarmtouch_protocol.h"

namespace testing {

namespace proto = swarmtouch::proto;
using swarmtouch::glove::ByteSink;
using swarmtouch::glove::Glove;
using swarmtouch::glove::MotorOutput;
using swarmtouch::glove::Storage;
using swarmtouch::glove::SupplySensor;

/// One motor duty change at a simulated time.
struct DutyChange {
  uint32_t t_ms;
  uint8_t motor;
  uint8_t duty;
  bool operator==(const DutyChange& o) const { return t_ms == o.t_ms && motor == o.motor && duty == o.duty; }
};

}  // namespace testing

namespace doctest {
template <>
struct StringMaker<testing::DutyChange> {
  static String convert(const testing::DutyChange& d) {
    return String("{t=") + toString(d.t_ms) + " motor=" + toString(static_cast<int>(d.motor)) +
           " duty=" + toString(static_cast<int>(d.duty)) + "}";
  }
};
}  // namespace doctest

namespace testing {

/// Records every setDuty() with the simulated time.
class RecordingMotors : public MotorOutput {
 public:
  explicit RecordingMotors(const uint32_t& clock) : clock_(clock) { memset(duty, 0, sizeof duty); }
  void setDuty(uint8_t motor, uint8_t d) override {
    REQUIRE(motor < proto::MOTOR_COUNT);
    duty[motor] = d;
    changes.push_back(DutyChange{clock_, motor, d});
  }
  bool allOff() const {
    for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m)
      if (duty[m] != 0) return false;
    return true;
  }
  uint8_t duty[proto::MOTOR_COUNT];
  std::vector<DutyChange> changes;

 private:
  const uint32_t& clock_;
};

/// An erased EEPROM (all 0xFF); can be told to drop writes to simulate a failing cell.
class MemoryStorage : public Storage {
 public:
  MemoryStorage() : fail_writes(false) { memset(bytes, 0xFF, sizeof bytes); }
  void read(uint16_t address, uint8_t* data, uint8_t n) override { memcpy(data, bytes + address, n); }
  void write(uint16_t address, const uint8_t* data, uint8_t n) override {
    if (!fail_writes) memcpy(bytes + address, data, n);
  }
  uint8_t bytes[1024];
  bool fail_writes;
};

/// A supply whose voltage the test sets; counts how often the core read it.
class FixedSupply : public SupplySensor {
 public:
  FixedSupply() : mv(5000), reads(0) {}
  uint16_t supplyMv() override {
    ++reads;
    return mv;
  }
  uint16_t mv;
  int reads;
};

/// Decodes the glove's replies as the host would.
class Replies : public ByteSink {
 public:
  void write(const uint8_t* data, uint8_t n) override {
    for (uint8_t i = 0; i < n; ++i) feed(data[i]);
  }
  void on(const proto::FrameView&, const proto::Ack& m) { acks.push_back(m); }
  void on(const proto::FrameView&, const proto::Nack& m) { nacks.push_back(m); }
  void on(const proto::FrameView&, const proto::Pong& m) { pongs.push_back(m); }
  void on(const proto::FrameView&, const proto::Status& m) { statuses.push_back(m); }
  void on(const proto::FrameView&, const proto::Calibration& m) { calibrations.push_back(m); }
  void on(const proto::FrameView&, const proto::Event& m) { events.push_back(m); }
  void on(const proto::FrameView&, const proto::Identity& m) { identities.push_back(m); }
  void on(const proto::FrameView&, const proto::Boot&) { ++boots; }
  void clear() {
    boots = 0;
    acks.clear();
    nacks.clear();
    pongs.clear();
    statuses.clear();
    calibrations.clear();
    events.clear();
    identities.clear();
  }
  std::vector<proto::Ack> acks;
  std::vector<proto::Nack> nacks;
  std::vector<proto::Pong> pongs;
  std::vector<proto::Status> statuses;
  std::vector<proto::Calibration> calibrations;
  std::vector<proto::Event> events;
  std::vector<proto::Identity> identities;
  int boots = 0;
  int bad_frames = 0;

 private:
  void feed(uint8_t b) {
    if (b != 0) {
      buf_.push_back(b);
      return;
    }
    if (buf_.empty()) return;
    proto::FrameView f;
    if (proto::parse_frame(buf_.data(), buf_.size(), f) != proto::DropReason::NONE ||
        proto::dispatch_to_host(f, *this) != proto::DropReason::NONE)
      ++bad_frames;
    buf_.clear();
  }
  std::vector<uint8_t> buf_;
};

/// A glove on a simulated clock, with helpers to send frames and let time pass.
struct GloveFixture {
  uint32_t now;
  RecordingMotors motors;
  Replies replies;
  MemoryStorage storage;
  FixedSupply supply;
  Glove glove;
  uint8_t seq;

  explicit GloveFixture(uint32_t start_ms = 1000)
      : now(start_ms), motors(now), glove(motors, replies, storage, supply), seq(0) {
    glove.begin(now);
    REQUIRE(replies.boots == 1);  // the boot announcement
    REQUIRE(replies.identities.empty());
    motors.changes.clear();
    replies.clear();
  }

  /// The wire bytes of @p m as the host sends it, with sequence number @p s.
  template <class Message>
  std::vector<uint8_t> frame(const Message& m, uint8_t s) {
    uint8_t wire[proto::MAX_WIRE_FRAME_BYTES];
    const size_t n = proto::encode_frame(m, s, wire);
    return std::vector<uint8_t>(wire, wire + n);
  }

  /// Feed raw bytes at the current time.
  void bytes(const uint8_t* data, size_t n) {
    for (size_t i = 0; i < n; ++i) glove.onByte(data[i], now);
  }
  void bytes(const std::vector<uint8_t>& data) { bytes(data.data(), data.size()); }

  /// Send a message as the host does; returns the sequence number used.
  template <class Message>
  uint8_t send(const Message& m) {
    uint8_t wire[proto::MAX_WIRE_FRAME_BYTES];
    const uint8_t s = seq++;
    bytes(wire, proto::encode_frame(m, s, wire));
    glove.tick(now);
    return s;
  }

  /// Let time pass to @p until_ms, ticking every @p step_ms; with heartbeats every
  /// @p heartbeat_ms (0 = none) so the watchdog stays fed.
  void runUntil(uint32_t until_ms, uint32_t heartbeat_ms = 0, uint32_t step_ms = 1) {
    uint32_t next_heartbeat = now + heartbeat_ms;
    while (static_cast<int32_t>(until_ms - now) > 0) {
      const uint32_t left = until_ms - now;
      now += left < step_ms ? left : step_ms;
      glove.tick(now);
      if (heartbeat_ms && static_cast<int32_t>(now - next_heartbeat) >= 0) {
        send(proto::Heartbeat());
        next_heartbeat += heartbeat_ms;
      }
    }
  }
  void runFor(uint32_t ms, uint32_t heartbeat_ms = 0, uint32_t step_ms = 1) { runUntil(now + ms, heartbeat_ms, step_ms); }
};

inline proto::Play play(uint8_t pattern, uint8_t repeat = 1, uint8_t priority = 0) {
  proto::Play p;
  p.pattern = pattern;
  p.repeat = repeat;
  p.priority = priority;
  return p;
}

/// The duty changes a pattern should produce, played once from @p t0 with the default duties,
/// computed from the generated tables (not from the player's code).
inline std::vector<DutyChange> expectedTimeline(uint8_t pattern, uint32_t t0, uint8_t repeats = 1) {
  std::vector<DutyChange> out;
  proto::BuiltinPattern p;
  REQUIRE(proto::builtin_pattern(pattern, p));
  uint32_t t = t0;
  for (uint8_t r = 0; r < repeats; ++r) {
    for (uint8_t k = 0; k < p.step_count; ++k) {
      proto::Step s;
      proto::builtin_step(static_cast<uint8_t>(p.first_step + k), s);
      for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m)
        if (s.levels[m]) out.push_back(DutyChange{t, m, proto::LEVEL_DEFAULT_DUTY[s.levels[m]]});
      for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m)
        if (s.levels[m]) out.push_back(DutyChange{t + s.duration_ms, m, 0});
      t += s.duration_ms + s.gap_ms;
    }
  }
  return out;
}

}  // namespace testing

#endif  // SWARMTOUCH_TEST_GLOVE_FIXTURE_H
