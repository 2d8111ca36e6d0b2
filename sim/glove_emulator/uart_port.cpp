#include "uart_port.h"

#include <errno.h>
#include <fcntl.h>
#include <stdlib.h>
#include <termios.h>
#include <unistd.h>

namespace emulator {

namespace {

// Far more than the UNO's 64-byte transmit ring: beyond this nobody is listening.
constexpr size_t TX_LIMIT_BYTES = 65536;
// A host that writes faster than the modelled wire: stop reading until the backlog drains,
// as a real UART's flow would hold the sender back.
constexpr size_t RX_LIMIT_BYTES = 65536;

bool setRaw(int fd) {
  termios t;
  if (tcgetattr(fd, &t) != 0) return false;
  cfmakeraw(&t);
  return tcsetattr(fd, TCSANOW, &t) == 0;
}

bool setNonBlocking(int fd) {
  const int flags = fcntl(fd, F_GETFL);
  return flags >= 0 && fcntl(fd, F_SETFL, flags | O_NONBLOCK) == 0;
}

}  // namespace

UartPort::~UartPort() {
  if (!link_path_.empty()) unlink(link_path_.c_str());
}

bool UartPort::wantsRead() const { return rx_.size() < RX_LIMIT_BYTES; }

bool UartPort::openPty(const std::string& link_path) {
  fd_ = posix_openpt(O_RDWR | O_NOCTTY);
  if (fd_ < 0 || grantpt(fd_) != 0 || unlockpt(fd_) != 0) return false;
  const char* name = ptsname(fd_);
  if (!name) return false;
  slave_path_ = name;
  slave_fd_ = open(name, O_RDWR | O_NOCTTY);
  if (slave_fd_ < 0 || !setRaw(slave_fd_) || !setNonBlocking(fd_)) return false;
  if (!link_path.empty()) {
    unlink(link_path.c_str());
    if (symlink(name, link_path.c_str()) != 0) return false;
    link_path_ = link_path;
  }
  return true;
}

bool UartPort::adopt(int fd) {
  fd_ = fd;
  return setNonBlocking(fd_);
}

void UartPort::setBaud(uint32_t baud) { baud_ = baud; }

bool UartPort::readAvailable(uint64_t now_us) {
  uint8_t buf[512];
  while (rx_.size() < RX_LIMIT_BYTES) {
    const ssize_t n = read(fd_, buf, sizeof buf);
    if (n > 0) {
      uint64_t due = rx_.empty() ? now_us : rx_.back().due_us;
      if (due < now_us) due = now_us;
      for (ssize_t i = 0; i < n; ++i) {
        due += byteUs();  // a byte is received once its last bit has been shifted in
        rx_.push_back(TimedByte{due, buf[i]});
      }
      continue;
    }
    if (n == 0) return false;  // an fd peer closed for good
    if (errno == EAGAIN || errno == EWOULDBLOCK) return true;
    if (errno == EINTR) continue;
    // EIO on a pty master means no slave is open; we hold one, so this is a real failure.
    return false;
  }
  return true;
}

bool UartPort::popDue(uint64_t now_us, uint8_t& byte) {
  if (rx_.empty() || rx_.front().due_us > now_us) return false;
  byte = rx_.front().byte;
  rx_.pop_front();
  return true;
}

void UartPort::write(const uint8_t* data, uint8_t n) {
  uint64_t due = tx_.empty() ? now_us_ : tx_.back().due_us;
  if (due < now_us_) due = now_us_;
  for (uint8_t i = 0; i < n; ++i) {
    if (tx_.size() >= TX_LIMIT_BYTES) {
      tx_.pop_front();
      ++tx_overflow_;
    }
    due += byteUs();
    tx_.push_back(TimedByte{due, data[i]});
  }
}

bool UartPort::flush(uint64_t now_us) {
  uint8_t buf[512];
  while (!tx_.empty() && tx_.front().due_us <= now_us) {
    size_t n = 0;
    while (n < sizeof buf && n < tx_.size() && tx_[n].due_us <= now_us) {
      buf[n] = tx_[n].byte;
      ++n;
    }
    const ssize_t written = ::write(fd_, buf, n);
    if (written > 0) {
      tx_.erase(tx_.begin(), tx_.begin() + written);
      continue;
    }
    if (written < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return true;  // the host is not reading
    if (written < 0 && errno == EINTR) continue;
    return false;
  }
  return true;
}

uint64_t UartPort::nextDueUs() const {
  uint64_t next = UINT64_MAX;
  if (!rx_.empty()) next = rx_.front().due_us;
  if (!tx_.empty() && tx_.front().due_us < next) next = tx_.front().due_us;
  return next;
}

}  // namespace emulator
