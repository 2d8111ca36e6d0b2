/// @file
/// The glove's UART as the emulator sees it: a pty (or an inherited fd), with the wire's byte
/// time modelled in both directions when a baud rate is given.
#ifndef SWARMTOUCH_GLOVE_EMULATOR_UART_PORT_H
#define SWARMTOUCH_GLOVE_EMULATOR_UART_PORT_H

#include <stdint.h>

#include <deque>
#include <string>

#include "core/hardware.h"

namespace emulator {

/// A byte and the time [us, monotonic] at which the receiving side has it.
struct TimedByte {
  uint64_t due_us;
  uint8_t byte;
};

/// Non-blocking UART endpoint. Received bytes become due one byte time apart (as a real UART
/// shifts them in); sent bytes leave one byte time apart. With baud 0 both are immediate.
class UartPort : public swarmtouch::glove::ByteSink {
 public:
  UartPort() {}
  UartPort(const UartPort&) = delete;
  UartPort& operator=(const UartPort&) = delete;
  /// Removes the symlink made by openPty().
  ~UartPort();

  /// Open a new pty; the host opens slavePath(). Returns false with errno set on failure.
  bool openPty(const std::string& link_path);
  /// Use an inherited, already connected fd (a socketpair or a pty master).
  bool adopt(int fd);
  void setBaud(uint32_t baud);

  int fd() const { return fd_; }
  const std::string& slavePath() const { return slave_path_; }

  /// Read what the fd has now, stamped as arriving at @p now_us. Returns false on a fatal error.
  bool readAvailable(uint64_t now_us);
  /// Pop the next received byte that is due at @p now_us.
  bool popDue(uint64_t now_us, uint8_t& byte);
  /// Write the sent bytes that are due at @p now_us (as many as the fd takes).
  bool flush(uint64_t now_us);
  /// Earliest time something is due in either direction, or UINT64_MAX.
  uint64_t nextDueUs() const;
  bool wantsWrite(uint64_t now_us) const { return !tx_.empty() && tx_.front().due_us <= now_us; }
  /// Whether more received bytes fit the backlog.
  bool wantsRead() const;
  /// Bytes thrown away because nobody read the port for too long.
  uint64_t txOverflowBytes() const { return tx_overflow_; }

  /// ByteSink: the firmware sends a reply.
  void write(const uint8_t* data, uint8_t n) override;
  /// The clock the firmware's writes are stamped with.
  void setNow(uint64_t now_us) { now_us_ = now_us; }

 private:
  uint64_t byteUs() const { return baud_ ? (10000000ull + baud_ - 1) / baud_ : 0; }

  int fd_ = -1;
  int slave_fd_ = -1;  // held open so the master never sees a hang-up between host sessions
  std::string slave_path_;
  std::string link_path_;
  uint32_t baud_ = 0;
  uint64_t now_us_ = 0;
  std::deque<TimedByte> rx_;
  std::deque<TimedByte> tx_;
  uint64_t tx_overflow_ = 0;
};

}  // namespace emulator

#endif  // SWARMTOUCH_GLOVE_EMULATOR_UART_PORT_H
