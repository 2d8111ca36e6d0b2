// The link: watchdog, replies, and survival of any garbage the radio delivers.
#include "support/glove_fixture.h"

using namespace testing;

namespace {

std::vector<uint8_t> wire(const uint8_t* data, size_t n) { return std::vector<uint8_t>(data, data + n); }

template <class Message>
std::vector<uint8_t> frameOf(const Message& m, uint8_t seq) {
  uint8_t buf[proto::MAX_WIRE_FRAME_BYTES];
  return wire(buf, proto::encode_frame(m, seq, buf));
}

/// A frame with a good CRC but the given header fields and payload.
std::vector<uint8_t> rawFrame(uint32_t schema, uint8_t msg_id, const std::vector<uint8_t>& payload) {
  uint8_t out[proto::MAX_WIRE_FRAME_BYTES + 8];
  const size_t n = proto::frame_payload(schema, 1, msg_id, payload.data(), static_cast<uint8_t>(payload.size()), out);
  return wire(out, n);
}

}  // namespace

TEST_CASE("watchdog stops all motors exactly when no valid frame has arrived for the timeout") {
  GloveFixture g;
  g.send(play(proto::pattern_id::CC, 0));
  g.runFor(5000, 250);  // heartbeats keep it alive for five seconds
  CHECK(g.glove.player().playing());
  CHECK(g.glove.counters().watchdog_stops == 0);
  const uint32_t last_valid = g.now;  // runFor sent a heartbeat at its last tick
  g.runFor(proto::WATCHDOG_TIMEOUT_MS - 1);
  CHECK(g.glove.player().playing());
  g.runFor(1);
  CHECK_FALSE(g.glove.player().playing());
  CHECK(g.motors.allOff());
  CHECK(g.glove.counters().watchdog_stops == 1);
  CHECK(g.motors.changes.back().t_ms <= last_valid + proto::WATCHDOG_TIMEOUT_MS);
  const proto::Event& e = g.replies.events.back();
  CHECK(e.kind == static_cast<uint8_t>(proto::EventKind::WATCHDOG));
  CHECK(e.pattern == proto::pattern_id::CC);
  CHECK(e.uptime_ms == last_valid + proto::WATCHDOG_TIMEOUT_MS);
  g.runFor(5000);
  CHECK(g.glove.counters().watchdog_stops == 1);  // trips once per silence
}

TEST_CASE("watchdog is re-armed by the next valid frame and works across the wraparound") {
  GloveFixture g(0xFFFFFFFFu - 300u);
  g.send(play(proto::pattern_id::EC, 0));
  g.runFor(proto::WATCHDOG_TIMEOUT_MS + 10);
  CHECK(g.glove.counters().watchdog_stops == 1);
  g.send(play(proto::pattern_id::EC, 0));
  CHECK(g.glove.player().playing());
  g.runFor(proto::WATCHDOG_TIMEOUT_MS + 10);
  CHECK(g.glove.counters().watchdog_stops == 2);
  CHECK(g.motors.allOff());
}

TEST_CASE("watchdog does not trip before the host ever spoke") {
  GloveFixture g;
  g.runFor(10 * proto::WATCHDOG_TIMEOUT_MS);
  CHECK(g.glove.counters().watchdog_stops == 0);
}

TEST_CASE("status reports identity and what is playing and every counter") {
  GloveFixture g;
  g.send(play(proto::pattern_id::ED, 0, 7));
  const uint8_t garbage[] = {0x13, 0x37, 0x00};
  g.bytes(garbage, sizeof garbage);
  g.send(proto::GetStatus());
  REQUIRE(g.replies.statuses.size() == 1);
  const proto::Status& s = g.replies.statuses[0];
  CHECK(s.schema_hash == proto::SCHEMA_HASH);
  CHECK(s.fw_major == proto::FIRMWARE_VERSION_MAJOR);
  CHECK(s.fw_minor == proto::FIRMWARE_VERSION_MINOR);
  CHECK(s.fw_patch == proto::FIRMWARE_VERSION_PATCH);
  CHECK(s.pattern == proto::pattern_id::ED);
  CHECK(s.priority == 7);
  CHECK(s.uptime_ms == g.now);
  CHECK(s.frames_ok == 1);  // the Play; GetStatus is counted after its reply
  CHECK(s.bad_cobs + s.bad_length + s.bad_crc == 1);
  CHECK(s.calibration_source == static_cast<uint8_t>(proto::CalibrationSource::DEFAULTS));
}

TEST_CASE("ping is answered with its nonce and identify with the identity") {
  GloveFixture g;
  proto::Ping p;
  p.nonce = 0xC0FFEE42u;
  g.send(p);
  REQUIRE(g.replies.pongs.size() == 1);
  CHECK(g.replies.pongs[0].nonce == 0xC0FFEE42u);
  g.send(proto::Identify());
  REQUIRE(g.replies.identities.size() == 1);
  CHECK(g.replies.identities[0].schema_hash == proto::SCHEMA_HASH);
  CHECK(g.replies.identities[0].protocol_version == proto::PROTOCOL_VERSION);
}

TEST_CASE("a frame from a host built from another spec is counted and answered with our identity") {
  GloveFixture g;
  g.bytes(rawFrame(proto::SCHEMA_HASH ^ 0x00010000u, proto::Play::ID, {1, 1, 0}));
  CHECK(g.glove.counters().bad_schema == 1);
  CHECK_FALSE(g.glove.player().playing());
  REQUIRE(g.replies.identities.size() == 1);
  CHECK(g.replies.identities[0].schema_hash == proto::SCHEMA_HASH);
}

TEST_CASE("bad CRC and truncated and oversize and bad COBS frames are counted and not answered") {
  GloveFixture g;
  std::vector<uint8_t> f = frameOf(play(proto::pattern_id::CD), 1);
  std::vector<uint8_t> bad_crc = f;
  bad_crc[bad_crc.size() - 2] ^= 0x01;
  g.bytes(bad_crc);
  std::vector<uint8_t> truncated(f.begin(), f.begin() + 6);
  truncated.push_back(0);
  g.bytes(truncated);
  std::vector<uint8_t> oversize(proto::MAX_ENCODED_FRAME_BYTES + 40, 0x55);
  oversize.push_back(0);
  g.bytes(oversize);
  const uint8_t bad_cobs[] = {0x00, 0x09, 0x11, 0x22, 0x00};
  g.bytes(bad_cobs, sizeof bad_cobs);
  const swarmtouch::glove::Counters& c = g.glove.counters();
  CHECK(c.bad_crc == 1);
  CHECK(c.bad_cobs == 2);  // the truncated frame's block now runs past its end, too
  CHECK(c.oversize == 1);
  CHECK(c.frames_ok == 0);
  CHECK(g.replies.acks.empty());
  CHECK(g.replies.nacks.empty());
  CHECK(g.motors.changes.empty());
}

TEST_CASE("a frame with a good CRC but an unknown id or a wrong payload size is nacked") {
  GloveFixture g;
  g.bytes(rawFrame(proto::SCHEMA_HASH, 0x7F, {}));
  g.bytes(rawFrame(proto::SCHEMA_HASH, proto::Play::ID, {1, 1}));
  CHECK(g.glove.counters().unknown_id == 1);
  CHECK(g.glove.counters().bad_length == 1);
  REQUIRE(g.replies.nacks.size() == 2);
  CHECK(g.replies.nacks[0].reason == static_cast<uint8_t>(proto::NackReason::UNKNOWN_MESSAGE));
  CHECK(g.replies.nacks[0].msg_id == 0x7F);
  CHECK(g.replies.nacks[1].reason == static_cast<uint8_t>(proto::NackReason::BAD_PAYLOAD));
  CHECK(g.motors.changes.empty());
}

TEST_CASE("garbage on the line is counted and the next frame still plays") {
  GloveFixture g;
  std::vector<uint8_t> garbage;
  uint32_t x = 12345;
  for (int i = 0; i < 3000; ++i) {
    x = x * 1103515245u + 12345u;
    garbage.push_back(static_cast<uint8_t>(x >> 16));
  }
  g.bytes(garbage);
  const swarmtouch::glove::Counters before = g.glove.counters();
  CHECK(before.bad_cobs + before.bad_crc + before.bad_length + before.oversize + before.bad_schema > 0);
  CHECK(g.motors.allOff());
  const uint32_t t0 = g.now;
  g.send(play(proto::pattern_id::EI));
  CHECK(g.glove.player().pattern() == proto::pattern_id::EI);
  REQUIRE(!g.motors.changes.empty());
  CHECK(g.motors.changes.back() == (DutyChange{t0, 2, proto::LEVEL_DEFAULT_DUTY[proto::LEVEL_LOW]}));
}

TEST_CASE("a restarted glove announces itself once with Boot and never with an Identity") {
  uint32_t now = 0;
  RecordingMotors motors(now);
  Replies replies;
  MemoryStorage storage;
  FixedSupply supply;
  Glove glove(motors, replies, storage, supply);
  glove.begin(now);
  CHECK(replies.boots == 1);
  CHECK(replies.identities.empty());
  CHECK(replies.bad_frames == 0);
}

TEST_CASE("foreign-schema frames and garbage are answered with Identity and never with Boot") {
  GloveFixture g;
  g.bytes(rawFrame(0xDEADBEEFu, proto::Play::ID, {1, 1, 0}));
  for (uint32_t i = 0; i < 2000; ++i) {  // 20 s of line noise, a byte every 10 ms
    const uint8_t b = static_cast<uint8_t>((i * 73u + 11u) ^ (i >> 3));
    g.bytes(&b, 1);
    g.runFor(10, 250);
  }
  CHECK(g.replies.identities.size() >= 1);
  CHECK(g.replies.boots == 0);
}

TEST_CASE("status reports the supply the sensor measured and reads it only when asked") {
  GloveFixture g;
  g.runFor(500, 100);
  CHECK(g.supply.reads == 0);  // never on the tick path
  g.supply.mv = 4512;
  g.send(proto::GetStatus());
  REQUIRE(g.replies.statuses.size() == 1);
  CHECK(g.replies.statuses[0].supply_mv == 4512);
  CHECK(g.supply.reads == 1);
  g.supply.mv = 0;  // not measured yet
  g.send(proto::GetStatus());
  REQUIRE(g.replies.statuses.size() == 2);
  CHECK(g.replies.statuses[1].supply_mv == 0);
}

TEST_CASE("a retried command is answered again but not run twice") {
  GloveFixture g;
  const std::vector<uint8_t> play_cd = g.frame(play(proto::pattern_id::CD, 1, 3), 42);
  const uint32_t t0 = g.now;
  g.bytes(play_cd);
  g.runFor(150, 100);
  const size_t changes = g.motors.changes.size();
  g.bytes(play_cd);  // the host lost our Ack and sent the same frame again
  REQUIRE(g.replies.acks.size() == 2);
  CHECK(g.replies.acks[1].seq == 42);
  CHECK(g.motors.changes.size() == changes);  // the pattern was not restarted
  CHECK(g.replies.events.size() == 1);       // one STARTED, no PREEMPTED
  g.runFor(3500, 250);
  const std::vector<DutyChange> expected = expectedTimeline(proto::pattern_id::CD, t0);
  REQUIRE(g.motors.changes.size() == expected.size());
  for (size_t i = 0; i < expected.size(); ++i) CHECK(g.motors.changes[i] == expected[i]);
}

TEST_CASE("a retried refused command is refused again with the same reason") {
  GloveFixture g;
  g.send(play(proto::pattern_id::CD, 0, 9));
  const std::vector<uint8_t> low = g.frame(play(proto::pattern_id::EI, 1, 1), 77);
  g.bytes(low);
  g.bytes(low);
  REQUIRE(g.replies.nacks.size() == 2);
  CHECK(g.replies.nacks[1].seq == 77);
  CHECK(g.replies.nacks[1].reason == static_cast<uint8_t>(proto::NackReason::LOWER_PRIORITY));
}

TEST_CASE("a retry late inside the spec's retry window is still answered and not run again") {
  // The host's last retry comes reply_timeout_ms * command_retries after the first attempt,
  // which its config keeps below RETRY_WINDOW_MS (protocol/swarmtouch.toml).
  GloveFixture g;
  const std::vector<uint8_t> play_ec = g.frame(play(proto::pattern_id::EC, 0, 0), 9);
  g.bytes(play_ec);
  g.runFor(proto::RETRY_WINDOW_MS - 250, 250);
  g.bytes(play_ec);
  size_t started = 0;
  for (const proto::Event& e : g.replies.events) started += e.kind == static_cast<uint8_t>(proto::EventKind::STARTED);
  CHECK(started == 1);
  CHECK(g.replies.acks.size() == 2);
}

TEST_CASE("the same sequence number after the retry window is a new command") {
  GloveFixture g;
  const std::vector<uint8_t> play_ec = g.frame(play(proto::pattern_id::EC, 0, 0), 5);
  g.bytes(play_ec);
  g.runFor(proto::RETRY_WINDOW_MS + 500, 250);
  g.bytes(play_ec);  // 256 frames later the host's sequence numbers come round again
  size_t started = 0;
  for (const proto::Event& e : g.replies.events) started += e.kind == static_cast<uint8_t>(proto::EventKind::STARTED);
  CHECK(started == 2);
}
