#include "core/glove.h"

#include <string.h>

namespace swarmtouch {
namespace glove {

using proto::DropReason;
using proto::EventKind;
using proto::FrameView;
using proto::NackReason;

Glove::Glove(MotorOutput& motors, ByteSink& out, Storage& storage, SupplySensor& supply)
    : out_(out),
      storage_(storage),
      supply_(supply),
      library_(calibration_),
      player_(motors, library_),
      now_ms_(0),
      last_valid_ms_(0),
      link_alive_(false),
      tx_seq_(0),
      last_command_ms_(0),
      last_command_crc_(0),
      last_command_seq_(0),
      last_command_id_(0),
      last_command_nack_(0) {
  memset(&counters_, 0, sizeof counters_);
}

namespace {

/// Commands (Ack/Nack replies) and their retry window come from the spec (protocol/swarmtouch.toml:
/// `reply`, `echo`, retry_window_ms): a retry arrives within the host's window; later, the same
/// bytes are a new command (sequence numbers wrap every 256 frames).
bool isCommand(const FrameView& f) { return f.schema_hash == proto::SCHEMA_HASH && proto::is_command(f.msg_id); }

}  // namespace

void Glove::begin(uint32_t now_ms) {
  now_ms_ = now_ms;
  loadCalibration(storage_, calibration_);
  player_.stop();
  // Announce the (re)start: a host that was talking to us learns that custom patterns and any
  // unsaved calibration are gone. Boot, not Identity: Identity also answers every foreign-schema
  // frame (garbage that passed the CRC), so the host could not tell a restart from noise.
  send(proto::Boot());
}

bool Glove::answeredAlready(const FrameView& f) {
  if (last_command_id_ == 0 || !isCommand(f) || f.msg_id != last_command_id_ || f.seq != last_command_seq_ ||
      static_cast<uint32_t>(now_ms_ - last_command_ms_) >= proto::RETRY_WINDOW_MS ||
      proto::crc16(f.payload, f.payload_len) != last_command_crc_) {
    return false;
  }
  if (last_command_nack_) {
    nack(f, static_cast<NackReason>(last_command_nack_));
  } else {
    ack(f);
  }
  return true;
}

void Glove::rememberReply(const FrameView& f, uint8_t nack_reason) {
  if (!isCommand(f)) return;
  last_command_id_ = f.msg_id;
  last_command_seq_ = f.seq;
  last_command_crc_ = proto::crc16(f.payload, f.payload_len);
  last_command_ms_ = now_ms_;
  last_command_nack_ = nack_reason;
}

void Glove::onByte(uint8_t byte, uint32_t now_ms) {
  now_ms_ = now_ms;
  switch (reader_.feed(byte)) {
    case FrameReader::Result::NONE:
      return;
    case FrameReader::Result::DROPPED:
      countDrop(reader_.lastDrop());
      // The CRC held, so this is a peer built from another spec: tell it who we are.
      if (reader_.lastDrop() == DropReason::BAD_SCHEMA) sendIdentity();
      return;
    case FrameReader::Result::FRAME:
      handleFrame(reader_.frame());
      return;
  }
}

void Glove::handleFrame(const FrameView& f) {
  if (answeredAlready(f)) {
    ++counters_.frames_ok;
    last_valid_ms_ = now_ms_;
    link_alive_ = true;
    return;
  }
  const DropReason reason = proto::dispatch_to_glove(f, *this);
  if (reason == DropReason::NONE) {
    ++counters_.frames_ok;
    last_valid_ms_ = now_ms_;
    link_alive_ = true;
    return;
  }
  countDrop(reason);
  // Header and CRC are good, so seq and id are trustworthy: say why it was refused.
  nack(f, reason == DropReason::UNKNOWN_ID ? NackReason::UNKNOWN_MESSAGE : NackReason::BAD_PAYLOAD);
}

void Glove::countDrop(DropReason reason) {
  switch (reason) {
    case DropReason::BAD_COBS: ++counters_.bad_cobs; break;
    case DropReason::BAD_LENGTH: ++counters_.bad_length; break;
    case DropReason::OVERSIZE: ++counters_.oversize; break;
    case DropReason::BAD_CRC: ++counters_.bad_crc; break;
    case DropReason::BAD_SCHEMA: ++counters_.bad_schema; break;
    case DropReason::UNKNOWN_ID: ++counters_.unknown_id; break;
    case DropReason::NONE: break;
  }
}

void Glove::tick(uint32_t now_ms) {
  now_ms_ = now_ms;
  if (link_alive_ && static_cast<uint32_t>(now_ms - last_valid_ms_) >= proto::WATCHDOG_TIMEOUT_MS) {
    link_alive_ = false;
    ++counters_.watchdog_stops;
    const uint8_t was = player_.pattern();
    player_.stop();
    event(EventKind::WATCHDOG, was);
    return;
  }
  const uint8_t pattern = player_.pattern();
  if (player_.tick(now_ms)) event(EventKind::FINISHED, pattern);
}

bool Glove::mayPreempt(const FrameView& f, uint8_t priority) {
  if (player_.playing() && priority < player_.priority()) {
    nack(f, NackReason::LOWER_PRIORITY);
    return false;
  }
  return true;
}

void Glove::startPlaying(const FrameView& f, uint8_t started, uint8_t was, bool preempting) {
  // The motors changed first; only now spend time encoding the replies.
  ack(f);
  if (preempting) event(EventKind::PREEMPTED, was);
  event(EventKind::STARTED, started);
}

void Glove::on(const FrameView&, const proto::Identify&) { sendIdentity(); }

void Glove::on(const FrameView&, const proto::Heartbeat&) {}

void Glove::on(const FrameView&, const proto::Ping& m) {
  proto::Pong pong;
  pong.nonce = m.nonce;
  send(pong);
}

void Glove::on(const FrameView&, const proto::GetStatus&) {
  proto::Status s = counters_;
  s.fw_major = proto::FIRMWARE_VERSION_MAJOR;
  s.fw_minor = proto::FIRMWARE_VERSION_MINOR;
  s.fw_patch = proto::FIRMWARE_VERSION_PATCH;
  s.schema_hash = proto::SCHEMA_HASH;
  s.uptime_ms = now_ms_;
  s.pattern = player_.pattern();
  s.priority = player_.priority();
  s.calibration_source = static_cast<uint8_t>(calibration_.source);
  s.supply_mv = supply_.supplyMv();
  send(s);
}

void Glove::on(const FrameView& f, const proto::Play& m) {
  const uint8_t was = player_.pattern();
  const bool playing = player_.playing();
  if (m.pattern == proto::pattern_id::NONE) {  // "play nothing": a stop that respects priority
    if (!mayPreempt(f, m.priority)) return;
    player_.stop();
    ack(f);
    if (playing) event(EventKind::STOPPED, was);
    return;
  }
  const uint8_t refused = library_.check(m.pattern);
  if (refused) {
    nack(f, static_cast<NackReason>(refused));
    return;
  }
  if (!mayPreempt(f, m.priority)) return;
  player_.start(m.pattern, m.repeat, m.priority, calibration_.kick_ms, now_ms_);
  startPlaying(f, m.pattern, was, playing);
}

void Glove::on(const FrameView& f, const proto::Stop&) {
  const uint8_t was = player_.pattern();
  const bool playing = player_.playing();
  player_.stop();
  ack(f);
  if (playing) event(EventKind::STOPPED, was);
}

void Glove::on(const FrameView& f, const proto::DefinePattern& m) {
  const uint8_t slot_id = static_cast<uint8_t>(proto::CUSTOM_PATTERN_BASE + m.slot);
  // Never change a pattern under the player's feet.
  if (player_.playing() && player_.pattern() == slot_id && m.slot < proto::MAX_CUSTOM_PATTERNS) {
    player_.stop();
    event(EventKind::STOPPED, slot_id);
  }
  const uint8_t refused = library_.define(m);
  if (refused) {
    nack(f, static_cast<NackReason>(refused));
    return;
  }
  ack(f);
}

void Glove::on(const FrameView& f, const proto::TestMotor& m) {
  if (m.motor >= proto::MOTOR_COUNT || m.duration_ms == 0) {
    nack(f, NackReason::BAD_ARGUMENT);
    return;
  }
  if (!mayPreempt(f, m.priority)) return;
  const uint8_t was = player_.pattern();
  const bool playing = player_.playing();
  player_.startRaw(m.motor, m.duty, m.duration_ms, m.priority, now_ms_);
  startPlaying(f, proto::pattern_id::TEST_MOTOR, was, playing);
}

void Glove::on(const FrameView& f, const proto::SetCalibration& m) {
  if (m.kick_ms > proto::MAX_KICK_MS || m.save > 1) {
    nack(f, NackReason::BAD_ARGUMENT);
    return;
  }
  memcpy(calibration_.duty, m.duty, sizeof calibration_.duty);
  calibration_.kick_ms = m.kick_ms;
  calibration_.source = proto::CalibrationSource::HOST;
  if (m.save) {
    if (!saveCalibration(storage_, calibration_)) {
      nack(f, NackReason::STORAGE_FAILED);
      return;
    }
    calibration_.source = proto::CalibrationSource::EEPROM;
  }
  ack(f);
}

void Glove::on(const FrameView&, const proto::GetCalibration&) {
  proto::Calibration c;
  memcpy(c.duty, calibration_.duty, sizeof c.duty);
  c.kick_ms = calibration_.kick_ms;
  c.source = static_cast<uint8_t>(calibration_.source);
  send(c);
}

void Glove::ack(const FrameView& f) {
  rememberReply(f, 0);
  proto::Ack a;
  a.seq = f.seq;
  a.msg_id = f.msg_id;
  send(a);
}

void Glove::nack(const FrameView& f, NackReason reason) {
  rememberReply(f, static_cast<uint8_t>(reason));
  ++counters_.nacks;
  proto::Nack n;
  n.seq = f.seq;
  n.msg_id = f.msg_id;
  n.reason = static_cast<uint8_t>(reason);
  send(n);
}

void Glove::event(EventKind kind, uint8_t pattern) {
  proto::Event e;
  e.kind = static_cast<uint8_t>(kind);
  e.pattern = pattern;
  e.uptime_ms = now_ms_;
  send(e);
}

void Glove::sendIdentity() {
  proto::Identity id;
  id.schema_hash = proto::SCHEMA_HASH;
  id.protocol_version = proto::PROTOCOL_VERSION;
  id.fw_major = proto::FIRMWARE_VERSION_MAJOR;
  id.fw_minor = proto::FIRMWARE_VERSION_MINOR;
  id.fw_patch = proto::FIRMWARE_VERSION_PATCH;
  send(id);
}

template <class Message>
void Glove::send(const Message& m) {
  uint8_t wire[proto::MAX_WIRE_FRAME_BYTES];
  const size_t n = proto::encode_frame(m, tx_seq_++, wire);
  out_.write(wire, static_cast<uint8_t>(n));
}

}  // namespace glove
}  // namespace swarmtouch
