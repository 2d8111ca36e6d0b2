/// @file
/// Streaming frame reader: bytes in, checked frames out, resynchronising at every delimiter.
#ifndef SWARMTOUCH_GLOVE_FRAME_READER_H
#define SWARMTOUCH_GLOVE_FRAME_READER_H

#include "swarmtouch_protocol.h"

namespace swarmtouch {
namespace glove {

/// Collects bytes up to each 0x00 delimiter and checks the frame (COBS, length, CRC, schema).
/// Never fails on any input: a frame that cannot be used is reported as dropped with a reason.
class FrameReader {
 public:
  /// What one byte completed.
  enum class Result : uint8_t {
    NONE,     ///< nothing yet (mid-frame, or an empty frame between delimiters)
    FRAME,    ///< frame() is a checked frame (its payload still to be dispatched)
    DROPPED,  ///< lastDrop() says why; for BAD_SCHEMA, frame() holds the peer's header
  };

  FrameReader() : len_(0), overflow_(false), drop_(proto::DropReason::NONE) {}

  /// Feed one received byte.
  Result feed(uint8_t byte);
  /// The last frame completed by feed(); valid until the next byte is fed.
  const proto::FrameView& frame() const { return frame_; }
  /// Why the last dropped frame was dropped.
  proto::DropReason lastDrop() const { return drop_; }

 private:
  uint8_t buf_[proto::MAX_ENCODED_FRAME_BYTES];
  uint8_t len_;
  bool overflow_;
  proto::DropReason drop_;
  proto::FrameView frame_;
};

}  // namespace glove
}  // namespace swarmtouch

#endif  // SWARMTOUCH_GLOVE_FRAME_READER_H
