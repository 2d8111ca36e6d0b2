#include "core/frame_reader.h"

namespace swarmtouch {
namespace glove {

FrameReader::Result FrameReader::feed(uint8_t byte) {
  if (byte != 0) {
    if (len_ < sizeof buf_) {
      buf_[len_++] = byte;
    } else {
      overflow_ = true;  // keep discarding until the delimiter, then report once
    }
    return Result::NONE;
  }
  const uint8_t n = len_;
  const bool overflowed = overflow_;
  len_ = 0;
  overflow_ = false;
  if (overflowed) {
    drop_ = proto::DropReason::OVERSIZE;
    return Result::DROPPED;
  }
  if (n == 0) return Result::NONE;
  drop_ = proto::parse_frame(buf_, n, frame_);
  return drop_ == proto::DropReason::NONE ? Result::FRAME : Result::DROPPED;
}

}  // namespace glove
}  // namespace swarmtouch
