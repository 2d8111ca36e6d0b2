#include "core/calibration.h"

#include <string.h>

namespace swarmtouch {
namespace glove {
namespace {

constexpr uint8_t MAGIC0 = 'S';
constexpr uint8_t MAGIC1 = 'T';
// Bump when the record layout changes, so an old record reads as absent instead of garbage.
constexpr uint8_t LAYOUT_VERSION = 1;

void encodeRecord(const Calibration& cal, uint8_t* rec) {
  uint8_t* p = rec;
  *p++ = MAGIC0;
  *p++ = MAGIC1;
  *p++ = LAYOUT_VERSION;
  memcpy(p, cal.duty, sizeof cal.duty);
  p += sizeof cal.duty;
  *p++ = cal.kick_ms;
  const uint16_t crc = proto::crc16(rec, static_cast<size_t>(p - rec));
  *p++ = static_cast<uint8_t>(crc);
  *p++ = static_cast<uint8_t>(crc >> 8);
}

}  // namespace

void Calibration::setDefaults() {
  for (uint8_t m = 0; m < proto::MOTOR_COUNT; ++m) {
    for (uint8_t l = 0; l < ACTIVE_LEVELS; ++l) duty[m][l] = proto::LEVEL_DEFAULT_DUTY[l + 1];
  }
  kick_ms = 0;
  source = proto::CalibrationSource::DEFAULTS;
}

bool loadCalibration(Storage& storage, Calibration& out) {
  uint8_t rec[CALIBRATION_RECORD_BYTES];
  storage.read(CALIBRATION_ADDRESS, rec, sizeof rec);
  const uint8_t body = CALIBRATION_RECORD_BYTES - 2;
  const uint16_t crc = static_cast<uint16_t>(rec[body] | (rec[body + 1] << 8));
  const bool valid = rec[0] == MAGIC0 && rec[1] == MAGIC1 && rec[2] == LAYOUT_VERSION &&
                     proto::crc16(rec, body) == crc && rec[body - 1] <= proto::MAX_KICK_MS;
  if (!valid) {
    out.setDefaults();
    return false;
  }
  memcpy(out.duty, rec + 3, sizeof out.duty);
  out.kick_ms = rec[body - 1];
  out.source = proto::CalibrationSource::EEPROM;
  return true;
}

bool saveCalibration(Storage& storage, const Calibration& cal) {
  uint8_t rec[CALIBRATION_RECORD_BYTES];
  encodeRecord(cal, rec);
  storage.write(CALIBRATION_ADDRESS, rec, sizeof rec);
  uint8_t back[CALIBRATION_RECORD_BYTES];
  storage.read(CALIBRATION_ADDRESS, back, sizeof back);
  return memcmp(rec, back, sizeof rec) == 0;
}

}  // namespace glove
}  // namespace swarmtouch
