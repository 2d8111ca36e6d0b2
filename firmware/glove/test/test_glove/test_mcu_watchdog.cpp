// The MCU watchdog as the board's setup() and loop() use it (core/main_loop.h), on a simulated
// clock: started after the motors are off, fed once per pass, never firing in normal passes
// (the longest, a calibration save, included), firing when a pass hangs, and the boot after the
// reset turning every motor off. The real ELF's reset: tests/simavr/test_mcu_watchdog.py.
#include <deque>

#include "core/main_loop.h"
#include "support/glove_fixture.h"

using namespace testing;
using swarmtouch::glove::MCU_WATCHDOG_TIMEOUT_MS;
using swarmtouch::glove::Watchdog;
using swarmtouch::glove::bootGlove;
using swarmtouch::glove::loopPass;

namespace {

/// The AVR watchdog in system-reset mode on the simulated clock: it fires when more than its
/// timeout passes between two feeds (or the start and the first feed).
class SimulatedWatchdog : public Watchdog {
 public:
  explicit SimulatedWatchdog(const uint32_t& clock) : clock_(clock) {}
  void start(uint16_t timeout_ms) override {
    timeout = timeout_ms;
    running = true;
    last_feed = clock_;
    ++starts;
  }
  void feed() override {
    check();
    last_feed = clock_;
    ++feeds;
  }
  /// What the hardware would have done by now.
  void check() {
    if (running && clock_ - last_feed > timeout) fired = true;
  }
  uint16_t timeout = 0;
  bool running = false;
  bool fired = false;
  uint32_t last_feed = 0;
  int starts = 0;
  long feeds = 0;

 private:
  const uint32_t& clock_;
};

/// The loop is stuck: the test stands for the pass that never returns.
struct Hung {};

/// The UART's receive buffer; it can get stuck (a read that never returns, time passing).
struct Uart {
  explicit Uart(uint32_t& clock) : clock_(clock) {}
  int available() const { return static_cast<int>(bytes.size()); }
  int read() {
    if (stuck_for_ms) {
      clock_ += stuck_for_ms;
      throw Hung();
    }
    const int b = bytes.front();
    bytes.pop_front();
    return b;
  }
  template <class Message>
  void receive(const Message& m, uint8_t seq) {
    uint8_t wire[proto::MAX_WIRE_FRAME_BYTES];
    const size_t n = proto::encode_frame(m, seq, wire);
    bytes.insert(bytes.end(), wire, wire + n);
  }
  std::deque<uint8_t> bytes;
  uint32_t stuck_for_ms = 0;

 private:
  uint32_t& clock_;
};

/// EEPROM whose writes block as the ATmega328P's do (3.4 ms per byte).
class SlowEeprom : public MemoryStorage {
 public:
  explicit SlowEeprom(uint32_t& clock) : clock_(clock) {}
  void write(uint16_t address, const uint8_t* data, uint8_t n) override {
    clock_ += (34u * n + 9u) / 10u;
    MemoryStorage::write(address, data, n);
  }

 private:
  uint32_t& clock_;
};

/// The board: hardware on a simulated clock, a Glove in its RAM, setup() and loop().
struct Board {
  uint32_t now = 1000;
  RecordingMotors motors{now};
  Replies replies;
  SlowEeprom eeprom{now};
  FixedSupply supply;
  Uart uart{now};
  SimulatedWatchdog watchdog{now};
  Glove* glove = nullptr;
  uint8_t seq = 0;

  uint32_t clock() { return now; }

  ~Board() { delete glove; }

  /// Power-on or reset: RAM starts over (a new Glove), the hardware stays.
  void boot() {
    delete glove;
    glove = new Glove(motors, replies, eeprom, supply);
    watchdog.running = false;  // the init3 code stops it until setup() starts it again
    auto ms = [this]() { return now; };
    bootGlove(*glove, ms, watchdog);
  }
  void pass() {
    auto ms = [this]() { return now; };
    loopPass(*glove, uart, ms, watchdog);
  }
  /// Passes every millisecond for @p ms, with heartbeats every 250 ms.
  void run(uint32_t ms) {
    const uint32_t end = now + ms;
    uint32_t next_heartbeat = now;
    while (static_cast<int32_t>(end - now) > 0) {
      if (static_cast<int32_t>(now - next_heartbeat) >= 0) {
        uart.receive(proto::Heartbeat(), seq++);
        next_heartbeat += proto::HEARTBEAT_PERIOD_MS;
      }
      pass();
      ++now;
    }
  }
};

}  // namespace

TEST_CASE("setup turns the motors off first and then starts the watchdog; every pass feeds it") {
  Board b;
  b.boot();
  CHECK(b.watchdog.starts == 1);
  CHECK(b.watchdog.timeout == MCU_WATCHDOG_TIMEOUT_MS);
  CHECK(b.motors.changes.size() == proto::MOTOR_COUNT);  // Glove::begin: every motor set off
  CHECK(b.motors.allOff());
  CHECK(b.replies.boots == 1);
  b.uart.receive(play(proto::pattern_id::CC, 0), b.seq++);
  b.run(10000);  // ten seconds of a looping pattern with its heartbeats
  CHECK(b.watchdog.feeds == 10000);
  CHECK_FALSE(b.watchdog.fired);
  CHECK(b.glove->player().playing());
}

TEST_CASE("the longest pass that is no hang (a calibration save to EEPROM) does not fire it") {
  Board b;
  b.boot();
  b.run(100);
  proto::SetCalibration c;
  for (uint8_t i = 0; i < 15; ++i) c.duty[i] = static_cast<uint8_t>(100 + i);
  c.kick_ms = 20;
  c.save = 1;
  b.uart.receive(c, b.seq++);
  const uint32_t before = b.now;
  b.pass();
  const uint32_t pass_ms = b.now - before;
  CHECK(pass_ms >= 60);  // ~21 bytes at 3.4 ms
  CHECK(pass_ms * 3 < MCU_WATCHDOG_TIMEOUT_MS);
  CHECK_FALSE(b.watchdog.fired);
  CHECK(b.replies.acks.size() >= 1);
}

TEST_CASE("a pass that hangs fires the watchdog with the motors on; the boot after it turns them off") {
  Board b;
  b.boot();
  b.uart.receive(play(proto::pattern_id::CC, 0), b.seq++);
  b.run(300);
  for (int ms = 0; ms < 2000 && b.motors.allOff(); ++ms) b.run(1);  // into a pulse
  REQUIRE(b.glove->player().playing());
  REQUIRE_FALSE(b.motors.allOff());
  // The UART gets stuck in the next pass; the motors stay as they were (nothing ticks the
  // player), and no feed comes for longer than the timeout.
  b.uart.stuck_for_ms = MCU_WATCHDOG_TIMEOUT_MS + 1;
  b.uart.receive(proto::Heartbeat(), b.seq++);
  CHECK_THROWS_AS(b.pass(), Hung);
  b.watchdog.check();
  CHECK(b.watchdog.fired);
  const bool on_when_it_fired = !b.motors.allOff();
  b.uart.stuck_for_ms = 0;
  b.uart.bytes.clear();
  b.motors.changes.clear();
  b.replies.clear();
  b.boot();  // the MCU reset
  CHECK(on_when_it_fired);  // what a hang without a watchdog leaves running
  CHECK(b.motors.allOff());
  CHECK(b.motors.changes.size() == proto::MOTOR_COUNT);
  CHECK(b.replies.boots == 1);  // the host learns of the restart
  CHECK(b.watchdog.running);
  CHECK_FALSE(b.glove->player().playing());
}
