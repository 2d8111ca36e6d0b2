// ---------------------------------------------------------------------------------------------
// Codec and framing (from protocol/gen/templates/cpp_runtime.h).

/// CRC-16/CCITT-FALSE step (poly 0x1021, MSB first); start from 0xFFFF.
inline uint16_t crc16_update(uint16_t crc, uint8_t byte) {
#ifdef __AVR__
  return _crc_xmodem_update(crc, byte);
#else
  crc = static_cast<uint16_t>(crc ^ (static_cast<uint16_t>(byte) << 8));
  for (uint8_t i = 0; i < 8; ++i) {
    crc = (crc & 0x8000u) ? static_cast<uint16_t>((crc << 1) ^ 0x1021u) : static_cast<uint16_t>(crc << 1);
  }
  return crc;
#endif
}

/// CRC-16/CCITT-FALSE of @p n bytes.
inline uint16_t crc16(const uint8_t* data, size_t n, uint16_t crc = 0xFFFFu) {
  for (size_t i = 0; i < n; ++i) crc = crc16_update(crc, data[i]);
  return crc;
}

/// COBS-encode @p n bytes into @p out (room for n + n/254 + 1 bytes); returns the encoded length.
inline size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out) {
  size_t code_at = 0;
  size_t w = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; ++i) {
    if (in[i] == 0) {
      out[code_at] = code;
      code_at = w++;
      code = 1;
    } else {
      out[w++] = in[i];
      if (++code == 0xFF) {
        out[code_at] = code;
        code_at = w++;
        code = 1;
      }
    }
  }
  out[code_at] = code;
  return w;
}

/// Decode COBS in place; returns false on an invalid encoding, else sets @p out_len.
inline bool cobs_decode(uint8_t* buf, size_t n, size_t& out_len) {
  size_t r = 0;
  size_t w = 0;
  while (r < n) {
    const uint8_t code = buf[r];
    if (code == 0 || r + code > n) return false;
    ++r;
    for (uint8_t i = 1; i < code; ++i) {
      if (buf[r] == 0) return false;
      buf[w++] = buf[r++];
    }
    if (code != 0xFF && r < n) buf[w++] = 0;
  }
  out_len = w;
  return true;
}

namespace detail {

/// Little-endian writer into a buffer the caller sized from MAX_SIZE.
struct Writer {
  uint8_t* p;
  void u8(uint8_t v) { *p++ = v; }
  void u16(uint16_t v) {
    u8(static_cast<uint8_t>(v));
    u8(static_cast<uint8_t>(v >> 8));
  }
  void u32(uint32_t v) {
    u16(static_cast<uint16_t>(v));
    u16(static_cast<uint16_t>(v >> 16));
  }
  void i8(int8_t v) { u8(static_cast<uint8_t>(v)); }
  void i16(int16_t v) { u16(static_cast<uint16_t>(v)); }
  void i32(int32_t v) { u32(static_cast<uint32_t>(v)); }
  void f32(float v) {
    uint32_t u;
    memcpy(&u, &v, sizeof u);
    u32(u);
  }
};

/// Little-endian reader that records running past the end instead of reading it.
struct Reader {
  const uint8_t* p;
  const uint8_t* end;
  bool ok;
  uint8_t u8() {
    if (p >= end) {
      ok = false;
      return 0;
    }
    return *p++;
  }
  uint16_t u16() {
    const uint16_t lo = u8();
    return static_cast<uint16_t>(lo | (static_cast<uint16_t>(u8()) << 8));
  }
  uint32_t u32() {
    const uint32_t lo = u16();
    return lo | (static_cast<uint32_t>(u16()) << 16);
  }
  int8_t i8() { return static_cast<int8_t>(u8()); }
  int16_t i16() { return static_cast<int16_t>(u16()); }
  int32_t i32() { return static_cast<int32_t>(u32()); }
  float f32() {
    const uint32_t u = u32();
    float v;
    memcpy(&v, &u, sizeof v);
    return v;
  }
  bool done() const { return ok && p == end; }
};

}  // namespace detail

/// A checked frame: header fields and a pointer to the payload inside the caller's buffer.
struct FrameView {
  uint32_t schema_hash;  ///< SCHEMA_HASH, or UNIVERSAL_SCHEMA_HASH for universal messages
  uint8_t seq;           ///< sender's sequence number
  uint8_t msg_id;        ///< message id
  const uint8_t* payload;
  uint8_t payload_len;
};

/// Check one COBS-encoded frame (delimiters removed), decoding it in place in @p buf.
/// Returns DropReason::NONE and fills @p out, or why the frame must be dropped. On BAD_SCHEMA,
/// out.schema_hash holds the peer's hash. Message id and payload are checked by dispatch.
inline DropReason parse_frame(uint8_t* buf, size_t n, FrameView& out) {
  if (n > MAX_ENCODED_FRAME_BYTES) return DropReason::OVERSIZE;
  size_t len = 0;
  if (!cobs_decode(buf, n, len)) return DropReason::BAD_COBS;
  if (len < FRAME_OVERHEAD_BYTES) return DropReason::BAD_LENGTH;
  const size_t body = len - FRAME_CRC_BYTES;
  const uint16_t crc = static_cast<uint16_t>(buf[body] | (static_cast<uint16_t>(buf[body + 1]) << 8));
  if (crc16(buf, body) != crc) return DropReason::BAD_CRC;
  detail::Reader r = {buf, buf + FRAME_HEADER_BYTES, true};
  out.schema_hash = r.u32();
  out.seq = r.u8();
  out.msg_id = r.u8();
  out.payload = buf + FRAME_HEADER_BYTES;
  out.payload_len = static_cast<uint8_t>(body - FRAME_HEADER_BYTES);
  if (out.schema_hash != SCHEMA_HASH && out.schema_hash != UNIVERSAL_SCHEMA_HASH) return DropReason::BAD_SCHEMA;
  return DropReason::NONE;
}

/// Wrap an encoded payload as a wire frame `00 COBS(header payload crc) 00` into @p out
/// (MAX_WIRE_FRAME_BYTES); returns the number of bytes written.
inline size_t frame_payload(uint32_t schema_hash, uint8_t seq, uint8_t msg_id, const uint8_t* payload,
                            uint8_t payload_len, uint8_t* out) {
  uint8_t raw[MAX_FRAME_BYTES];
  detail::Writer w = {raw};
  w.u32(schema_hash);
  w.u8(seq);
  w.u8(msg_id);
  if (payload_len) memcpy(w.p, payload, payload_len);
  w.p += payload_len;
  w.u16(crc16(raw, static_cast<size_t>(w.p - raw)));
  out[0] = 0;
  const size_t n = cobs_encode(raw, static_cast<size_t>(w.p - raw), out + 1);
  out[n + 1] = 0;
  return n + 2;
}

/// Encode message @p m as a complete wire frame into @p out (MAX_WIRE_FRAME_BYTES).
template <class Message>
inline size_t encode_frame(const Message& m, uint8_t seq, uint8_t* out) {
  uint8_t payload[Message::MAX_SIZE > 0 ? Message::MAX_SIZE : 1] = {};
  const uint8_t n = encode(m, payload);
  return frame_payload(Message::UNIVERSAL ? UNIVERSAL_SCHEMA_HASH : SCHEMA_HASH, seq, Message::ID, payload, n, out);
}
