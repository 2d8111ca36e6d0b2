// Cross-language protocol tests: the generated C++ must encode every vector of
// protocol/vectors.json to the same bytes as the generated Python, decode them back to the same
// fields, and drop every invalid frame for the same reason.
#include "../doctest_main.h"

#include <string.h>

#include <vector>

#include "swarmtouch_protocol.h"

using namespace swarmtouch::proto;

namespace {

enum class Direction { ToGlove, ToHost };

/// Records which message a dispatcher delivered and whether it equals the expected one.
template <class Expected>
struct Capture {
  const Expected* expected;
  int calls;
  bool matched;
  void on(const FrameView&, const Expected& m) {
    ++calls;
    matched = (m == *expected);
  }
  template <class Other>
  void on(const FrameView&, const Other&) {
    ++calls;
  }
};

/// Counts deliveries of any message.
struct AnyMessage {
  int calls;
  template <class M>
  void on(const FrameView&, const M&) {
    ++calls;
  }
};

/// The COBS bytes between the leading and trailing delimiters of a wire frame.
std::vector<uint8_t> cobs_part(const uint8_t* wire, size_t n) {
  REQUIRE(n >= 2);
  REQUIRE(wire[0] == 0);
  REQUIRE(wire[n - 1] == 0);
  return std::vector<uint8_t>(wire + 1, wire + n - 1);
}

template <class Handler>
DropReason dispatch(const FrameView& f, Handler& h, Direction d) {
  return d == Direction::ToGlove ? dispatch_to_glove(f, h) : dispatch_to_host(f, h);
}

template <class Message>
void check_valid_vector(const Message& m, uint8_t seq, const uint8_t* wire, size_t n, Direction d) {
  uint8_t out[MAX_WIRE_FRAME_BYTES];
  const size_t len = encode_frame(m, seq, out);
  REQUIRE(len == n);
  CHECK(memcmp(out, wire, n) == 0);

  std::vector<uint8_t> buf = cobs_part(wire, n);
  FrameView f;
  REQUIRE(parse_frame(buf.data(), buf.size(), f) == DropReason::NONE);
  CHECK(f.seq == seq);
  CHECK(f.msg_id == Message::ID);
  CHECK(f.schema_hash == (Message::UNIVERSAL ? UNIVERSAL_SCHEMA_HASH : SCHEMA_HASH));
  Capture<Message> capture = {&m, 0, false};
  REQUIRE(dispatch(f, capture, d) == DropReason::NONE);
  CHECK(capture.calls == 1);
  CHECK(capture.matched);
}

void check_invalid_vector(const uint8_t* wire, size_t n, DropReason expected, Direction d) {
  std::vector<uint8_t> buf = cobs_part(wire, n);
  FrameView f;
  DropReason reason = parse_frame(buf.data(), buf.size(), f);
  AnyMessage any = {0};
  if (reason == DropReason::NONE) reason = dispatch(f, any, d);
  CHECK(static_cast<int>(reason) == static_cast<int>(expected));
  CHECK(any.calls == 0);
}

}  // namespace

#include "protocol_vectors.inc"

TEST_CASE("crc16 matches CRC-16/CCITT-FALSE check value") {
  const uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  CHECK(crc16(check, sizeof check) == 0x29B1);
}

TEST_CASE("cobs round-trips a 300-byte run with zeros and full 254-byte blocks") {
  uint8_t in[300];
  for (size_t i = 0; i < sizeof in; ++i) in[i] = static_cast<uint8_t>(i % 97 == 0 ? 0 : i);
  uint8_t enc[310];
  const size_t n = cobs_encode(in, sizeof in, enc);
  for (size_t i = 0; i < n; ++i) REQUIRE(enc[i] != 0);
  size_t out_len = 0;
  REQUIRE(cobs_decode(enc, n, out_len));
  REQUIRE(out_len == sizeof in);
  CHECK(memcmp(enc, in, sizeof in) == 0);
}

TEST_CASE("built-in pattern tables match the paper's CD and EI") {
  BuiltinPattern p;
  REQUIRE(builtin_pattern(pattern_id::CD, p));
  REQUIRE(p.step_count == 3);
  Step s;
  builtin_step(p.first_step, s);
  CHECK(s.levels[0] == LEVEL_LOW);
  CHECK(s.levels[4] == LEVEL_LOW);
  CHECK(s.levels[2] == LEVEL_OFF);
  CHECK(s.duration_ms == 200);
  CHECK(s.gap_ms == 600);
  REQUIRE(builtin_pattern(pattern_id::EI, p));
  builtin_step(p.first_step, s);
  CHECK(s.levels[2] == LEVEL_LOW);
  builtin_step(static_cast<uint8_t>(p.first_step + 2), s);
  CHECK(s.levels[0] == LEVEL_HIGH);
  CHECK(s.duration_ms == 300);
  CHECK_FALSE(builtin_pattern(pattern_id::NONE, p));
}
