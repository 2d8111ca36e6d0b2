#include "emulator_io.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

namespace emulator {

namespace proto = swarmtouch::proto;

uint64_t monotonicUs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<uint64_t>(ts.tv_sec) * 1000000ull + static_cast<uint64_t>(ts.tv_nsec) / 1000ull;
}

namespace {

void printMono(uint64_t mono_us) {
  printf("%llu.%06llu", static_cast<unsigned long long>(mono_us / 1000000ull),
         static_cast<unsigned long long>(mono_us % 1000000ull));
}

void printJsonString(const std::string& text) {
  putchar('"');
  for (char c : text) {
    if (c == '"' || c == '\\') putchar('\\');
    putchar(static_cast<unsigned char>(c) >= 0x20 ? c : ' ');
  }
  putchar('"');
}

}  // namespace

void JsonMotors::setDuty(uint8_t motor, uint8_t duty) {
  printf("{\"type\":\"motor\",\"t_ms\":%lu,\"mono_s\":", static_cast<unsigned long>(now_.glove_ms));
  printMono(now_.mono_us);
  printf(",\"motor\":%u,\"duty\":%u}\n", motor, duty);
  fflush(stdout);
}

bool EmulatedEeprom::open(const std::string& path, bool fail_writes, std::string& error) {
  memset(bytes_, 0xFF, sizeof bytes_);
  fail_writes_ = fail_writes;
  path_ = path;
  if (path_.empty()) return true;
  const int fd = ::open(path_.c_str(), O_RDONLY);
  if (fd < 0) {
    if (errno == ENOENT) return true;  // a new glove: erased EEPROM
    error = "cannot read EEPROM file " + path_ + ": " + strerror(errno);
    return false;
  }
  const ssize_t n = ::read(fd, bytes_, sizeof bytes_);
  close(fd);
  if (n < 0) {
    error = "cannot read EEPROM file " + path_ + ": " + strerror(errno);
    return false;
  }
  return true;
}

void EmulatedEeprom::read(uint16_t address, uint8_t* data, uint8_t n) {
  for (uint8_t i = 0; i < n; ++i) data[i] = address + i < SIZE_BYTES ? bytes_[address + i] : 0xFF;
}

void EmulatedEeprom::write(uint16_t address, const uint8_t* data, uint8_t n) {
  if (fail_writes_) return;
  for (uint8_t i = 0; i < n && address + i < SIZE_BYTES; ++i) bytes_[address + i] = data[i];
  if (path_.empty()) return;
  const int fd = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) {
    printError("cannot write EEPROM file");
    return;
  }
  if (::write(fd, bytes_, sizeof bytes_) != static_cast<ssize_t>(sizeof bytes_)) printError("short write to EEPROM file");
  close(fd);
}

void printReady(const std::string& port, bool stepped, uint32_t baud, const Now& now) {
  printf("{\"type\":\"ready\",\"port\":");
  printJsonString(port);
  printf(",\"clock\":\"%s\",\"baud\":%lu,\"t_ms\":%lu,\"mono_s\":", stepped ? "stepped" : "real",
         static_cast<unsigned long>(baud), static_cast<unsigned long>(now.glove_ms));
  printMono(now.mono_us);
  printf(",\"schema_hash\":%lu,\"protocol_version\":%u,\"firmware\":\"%u.%u.%u\",\"motor_count\":%u}\n",
         static_cast<unsigned long>(proto::SCHEMA_HASH), proto::PROTOCOL_VERSION, proto::FIRMWARE_VERSION_MAJOR,
         proto::FIRMWARE_VERSION_MINOR, proto::FIRMWARE_VERSION_PATCH, proto::MOTOR_COUNT);
  fflush(stdout);
}

void printTime(const Now& now) {
  printf("{\"type\":\"time\",\"t_ms\":%lu,\"mono_s\":", static_cast<unsigned long>(now.glove_ms));
  printMono(now.mono_us);
  printf("}\n");
  fflush(stdout);
}

void printReset(const Now& now) {
  printf("{\"type\":\"reset\",\"t_ms\":%lu}\n", static_cast<unsigned long>(now.glove_ms));
  fflush(stdout);
}

void printSupply(uint16_t mv) {
  printf("{\"type\":\"supply\",\"mv\":%u}\n", mv);
  fflush(stdout);
}

void printCounters(const swarmtouch::glove::Glove& glove, uint64_t tx_overflow_bytes, const Now& now) {
  const swarmtouch::glove::Counters& c = glove.counters();
  printf("{\"type\":\"counters\",\"t_ms\":%lu,\"frames_ok\":%lu,\"bad_cobs\":%lu,\"bad_length\":%lu,"
         "\"oversize\":%lu,\"bad_crc\":%lu,\"bad_schema\":%lu,\"unknown_id\":%lu,\"nacks\":%lu,"
         "\"watchdog_stops\":%lu,\"pattern\":%u,\"priority\":%u,\"tx_overflow_bytes\":%llu}\n",
         static_cast<unsigned long>(now.glove_ms), static_cast<unsigned long>(c.frames_ok),
         static_cast<unsigned long>(c.bad_cobs), static_cast<unsigned long>(c.bad_length),
         static_cast<unsigned long>(c.oversize), static_cast<unsigned long>(c.bad_crc),
         static_cast<unsigned long>(c.bad_schema), static_cast<unsigned long>(c.unknown_id),
         static_cast<unsigned long>(c.nacks), static_cast<unsigned long>(c.watchdog_stops), glove.player().pattern(),
         glove.player().priority(), static_cast<unsigned long long>(tx_overflow_bytes));
  fflush(stdout);
}

void printError(const std::string& message) {
  printf("{\"type\":\"error\",\"message\":");
  printJsonString(message);
  printf("}\n");
  fflush(stdout);
}

}  // namespace emulator
