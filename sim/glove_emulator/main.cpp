// Glove emulator: the glove firmware's core (firmware/glove/src/core, the very files the UNO build
// compiles) on a host clock, with its UART on a pty or an inherited fd. It replies exactly as the
// board does and prints every motor duty change as a JSON line. See README.md beside this file.
#include <errno.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <memory>
#include <string>

#include "core/glove.h"
#include "emulator_io.h"
#include "options.h"
#include "uart_port.h"

namespace emulator {

namespace {

volatile sig_atomic_t g_stop = 0;

void onSignal(int) { g_stop = 1; }

void installSignalHandlers() {
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = onSignal;  // no SA_RESTART: ppoll must return EINTR so the loop can end
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);  // a closed stdout shows up as a write error instead
}

timespec toTimespec(uint64_t us) {
  timespec ts;
  ts.tv_sec = static_cast<time_t>(us / 1000000ull);
  ts.tv_nsec = static_cast<long>((us % 1000000ull) * 1000ull);
  return ts;
}

}  // namespace

/// The firmware core wired to the emulated hardware, and the two clock loops that drive it.
class Emulator {
 public:
  explicit Emulator(const Options& options)
      : options_(options), motors_(now_) {}

  int run() {
    std::string error;
    if (!setUp(error)) {
      printError(error);
      fprintf(stderr, "glove_emulator: %s\n", error.c_str());
      return 1;
    }
    return options_.clock == ClockMode::STEPPED ? runStepped() : runRealTime();
  }

 private:
  bool setUp(std::string& error) {
    if (options_.clock == ClockMode::STEPPED && options_.baud) {
      error = "--baud paces the real-time clock; leave it out with --clock stepped";
      return false;
    }
    if (!eeprom_.open(options_.eeprom_path, options_.eeprom_fails, error)) return false;
    const bool uart_ok = options_.uart_fd >= 0 ? uart_.adopt(options_.uart_fd) : uart_.openPty(options_.link_path);
    if (!uart_ok) {
      error = std::string("cannot set up the UART: ") + strerror(errno);
      return false;
    }
    uart_.setBaud(options_.baud);
    t0_us_ = monotonicUs();
    setClock(t0_us_, options_.start_ms);
    const std::string port = options_.uart_fd >= 0 ? "fd:" + std::to_string(options_.uart_fd)
                             : options_.link_path.empty() ? uart_.slavePath()
                                                          : options_.link_path;
    printReady(port, options_.clock == ClockMode::STEPPED, options_.baud, now_);
    // Built after "ready", so the power-up motor-off lines are reported like every other change.
    supply_.mv = static_cast<uint16_t>(options_.supply_mv);
    glove_.reset(new swarmtouch::glove::Glove(motors_, uart_, eeprom_, supply_));
    glove_->begin(now_.glove_ms);
    return true;
  }

  void setClock(uint64_t mono_us, uint32_t glove_ms) {
    now_.mono_us = mono_us;
    now_.glove_ms = glove_ms;
    uart_.setNow(mono_us);
  }

  /// Real time: the glove clock is milliseconds since start; tick at every millisecond.
  int runRealTime() {
    while (!quit_ && !g_stop) {
      const uint64_t now_us = monotonicUs();
      setClock(now_us, options_.start_ms + static_cast<uint32_t>((now_us - t0_us_) / 1000ull));
      feedDueBytes();
      glove_->tick(now_.glove_ms);
      if (!uart_.flush(now_us)) return fail("the UART fd failed while writing");
      const uint64_t next_ms_us = t0_us_ + ((now_us - t0_us_) / 1000ull + 1ull) * 1000ull;
      uint64_t wake_us = uart_.nextDueUs();
      if (wake_us > next_ms_us) wake_us = next_ms_us;
      if (!waitForInput(wake_us > now_us ? wake_us - now_us : 0, true)) return 1;
    }
    return 0;
  }

  /// Stepped: the clock stands still except in "advance"; bytes are processed as they arrive,
  /// at the standing time, and never during an advance, so a run is deterministic.
  int runStepped() {
    while (!quit_ && !g_stop) {
      if (!waitForInput(UINT64_MAX, false)) return 1;
      setClock(monotonicUs(), now_.glove_ms);
      feedDueBytes();
      glove_->tick(now_.glove_ms);
      if (!uart_.flush(now_.mono_us)) return fail("the UART fd failed while writing");
    }
    return 0;
  }

  /// Wait up to @p timeout_us for UART or control input and take it in. False on a fatal error.
  bool waitForInput(uint64_t timeout_us, bool real_time) {
    pollfd fds[2];
    fds[0].fd = uart_.fd();
    fds[0].events = static_cast<short>((uart_.wantsRead() ? POLLIN : 0) | (uart_.wantsWrite(now_.mono_us) ? POLLOUT : 0));
    fds[1].fd = STDIN_FILENO;
    fds[1].events = POLLIN;
    const timespec ts = toTimespec(timeout_us);
    const int ready = ppoll(fds, 2, timeout_us == UINT64_MAX ? nullptr : &ts, nullptr);
    if (ready < 0) return errno == EINTR ? true : fail("poll failed");
    if (fds[0].revents & (POLLIN | POLLHUP | POLLERR)) {
      if (!uart_.readAvailable(real_time ? monotonicUs() : now_.mono_us)) return fail("the UART fd closed or failed");
    }
    if (fds[1].revents & (POLLIN | POLLHUP | POLLERR)) return readControl();
    return true;
  }

  void feedDueBytes() {
    uint8_t byte;
    while (uart_.popDue(now_.mono_us, byte)) glove_->onByte(byte, now_.glove_ms);
  }

  bool readControl() {
    char buf[256];
    const ssize_t n = read(STDIN_FILENO, buf, sizeof buf);
    if (n == 0) {  // whoever started us is gone
      quit_ = true;
      return true;
    }
    if (n < 0) return errno == EINTR || errno == EAGAIN ? true : fail("cannot read the control input");
    control_.append(buf, static_cast<size_t>(n));
    size_t eol;
    while ((eol = control_.find('\n')) != std::string::npos) {
      const std::string line = control_.substr(0, eol);
      control_.erase(0, eol + 1);
      command(line);
    }
    return true;
  }

  void command(const std::string& line) {
    unsigned long ms = 0;
    char extra = 0;
    if (line == "now") {
      printTime(now_);
    } else if (line == "counters") {
      printCounters(*glove_, uart_.txOverflowBytes(), now_);
    } else if (sscanf(line.c_str(), "supply %lu %c", &ms, &extra) == 1) {
      if (ms > 65535) {
        printError("supply takes millivolts 0..65535");
        return;
      }
      supply_.mv = static_cast<uint16_t>(ms);
      printSupply(supply_.mv);
    } else if (line == "reset") {
      // A power cycle (brown-out, reset button): RAM is gone and the core starts again from
      // EEPROM, announcing itself with Boot; only the clock goes on, as the emulator's output does.
      glove_.reset(new swarmtouch::glove::Glove(motors_, uart_, eeprom_, supply_));
      glove_->begin(now_.glove_ms);
      printReset(now_);
    } else if (line == "quit") {
      quit_ = true;
    } else if (sscanf(line.c_str(), "advance %lu %c", &ms, &extra) == 1) {
      if (options_.clock != ClockMode::STEPPED) {
        printError("advance needs --clock stepped; this emulator runs on real time");
        return;
      }
      advance(static_cast<uint32_t>(ms), false);
    } else if (sscanf(line.c_str(), "stall %lu %c", &ms, &extra) == 1) {
      if (options_.clock != ClockMode::STEPPED) {
        printError("stall needs --clock stepped; this emulator runs on real time");
        return;
      }
      advance(static_cast<uint32_t>(ms), true);
    } else {
      printError("unknown command '" + line + "': use advance MS, stall MS, now, counters, supply MV, reset or quit");
    }
  }

  /// Move the clock on by @p ms, ticking every millisecond, or with @p starved only once at the
  /// end: what the real-time loop does when the OS does not run it for that long (a busy host).
  void advance(uint32_t ms, bool starved) {
    // What the host wrote before asking is processed at the standing time first.
    setClock(monotonicUs(), now_.glove_ms);
    if (!uart_.readAvailable(now_.mono_us)) fail("the UART fd closed or failed");
    feedDueBytes();
    glove_->tick(now_.glove_ms);
    if (starved && ms) {
      setClock(monotonicUs(), now_.glove_ms + ms);
      glove_->tick(now_.glove_ms);
    }
    for (uint32_t i = 0; i < ms && !starved; ++i) {
      setClock(monotonicUs(), now_.glove_ms + 1);
      glove_->tick(now_.glove_ms);
    }
    uart_.flush(now_.mono_us);
    printTime(now_);
  }

  int fail(const char* what) {
    printError(std::string(what) + ": " + strerror(errno));
    quit_ = true;
    return 1;
  }

  Options options_;
  Now now_;
  JsonMotors motors_;
  UartPort uart_;
  EmulatedEeprom eeprom_;
  EmulatedSupply supply_;
  std::unique_ptr<swarmtouch::glove::Glove> glove_;
  std::string control_;
  uint64_t t0_us_ = 0;
  bool quit_ = false;
};

}  // namespace emulator

int main(int argc, char** argv) {
  emulator::Options options;
  if (!emulator::parseOptions(argc, argv, options)) return 2;
  emulator::installSignalHandlers();
  emulator::Emulator emu(options);
  return emu.run();
}
