/// @file
/// The glove's application logic: frames in, patterns on the motors, replies out, watchdog.
/// Pure C++ over the hardware interfaces; the board, the native tests and the emulator all run it.
#ifndef SWARMTOUCH_GLOVE_GLOVE_H
#define SWARMTOUCH_GLOVE_GLOVE_H

#include "core/calibration.h"
#include "core/frame_reader.h"
#include "core/hardware.h"
#include "core/pattern_library.h"
#include "core/player.h"
#include "swarmtouch_protocol.h"

namespace swarmtouch {
namespace glove {

/// The glove keeps its counters (frames_ok, bad_crc, ..., watchdog_stops) in the Status message
/// itself, so what it reports and what it counts cannot drift apart.
typedef proto::Status Counters;

/// The whole glove. Call begin() once, onByte() for every received byte and tick() as often as
/// possible (every loop iteration; at least every millisecond for exact edges).
class Glove {
 public:
  /// @p supply is read only when answering GetStatus (never on the tick path).
  Glove(MotorOutput& motors, ByteSink& out, Storage& storage, SupplySensor& supply);

  /// Load the calibration (or defaults), turn the motors off and announce the start (Boot).
  void begin(uint32_t now_ms);
  /// Feed one byte received from the host at @p now_ms.
  void onByte(uint8_t byte, uint32_t now_ms);
  /// Advance patterns and the link watchdog to @p now_ms.
  void tick(uint32_t now_ms);

  const Counters& counters() const { return counters_; }
  const Calibration& calibration() const { return calibration_; }
  const Player& player() const { return player_; }

  /// @name Message handlers (called by proto::dispatch_to_glove)
  ///@{
  void on(const proto::FrameView& f, const proto::Identify& m);
  void on(const proto::FrameView& f, const proto::Heartbeat& m);
  void on(const proto::FrameView& f, const proto::Ping& m);
  void on(const proto::FrameView& f, const proto::GetStatus& m);
  void on(const proto::FrameView& f, const proto::Play& m);
  void on(const proto::FrameView& f, const proto::Stop& m);
  void on(const proto::FrameView& f, const proto::DefinePattern& m);
  void on(const proto::FrameView& f, const proto::TestMotor& m);
  void on(const proto::FrameView& f, const proto::SetCalibration& m);
  void on(const proto::FrameView& f, const proto::GetCalibration& m);
  ///@}

 private:
  void handleFrame(const proto::FrameView& f);
  /// Whether @p f repeats the last command (the host retried after losing our reply); if so
  /// the reply is sent again and the command is not run twice.
  bool answeredAlready(const proto::FrameView& f);
  void rememberReply(const proto::FrameView& f, uint8_t nack_reason);
  void countDrop(proto::DropReason reason);
  /// Whether a command of @p priority may replace what is playing; nacks it if not.
  bool mayPreempt(const proto::FrameView& f, uint8_t priority);
  /// Replies after the player started @p started (replacing @p was when @p preempting).
  void startPlaying(const proto::FrameView& f, uint8_t started, uint8_t was, bool preempting);
  void ack(const proto::FrameView& f);
  void nack(const proto::FrameView& f, proto::NackReason reason);
  void event(proto::EventKind kind, uint8_t pattern);
  void sendIdentity();
  template <class Message>
  void send(const Message& m);

  ByteSink& out_;
  Storage& storage_;
  SupplySensor& supply_;
  Calibration calibration_;
  PatternLibrary library_;
  Player player_;
  FrameReader reader_;
  Counters counters_;
  uint32_t now_ms_;
  uint32_t last_valid_ms_;
  bool link_alive_;  // a valid frame arrived and the watchdog has not tripped since
  uint8_t tx_seq_;
  // The last command answered, to recognise the host's retries of it.
  uint32_t last_command_ms_;
  uint16_t last_command_crc_;
  uint8_t last_command_seq_;
  uint8_t last_command_id_;  // 0 = none
  uint8_t last_command_nack_;  // 0 = acked
};

}  // namespace glove
}  // namespace swarmtouch

#endif  // SWARMTOUCH_GLOVE_GLOVE_H
