# ---------------------------------------------------------------------------------------------
# Codec and framing (from protocol/gen/templates/python_runtime.py).


class _Scalar:
    __slots__ = ("name", "struct", "minimum", "maximum", "is_float")

    def __init__(self, name: str, char: str, minimum: float, maximum: float, is_float: bool = False):
        self.name = name
        self.struct = struct.Struct("<" + char)
        self.minimum = minimum
        self.maximum = maximum
        self.is_float = is_float

    def encode(self, value, where: str, out: bytearray) -> None:
        if self.is_float:
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise TypeError(f"{where} = {value!r}: expected a number ({self.name})")
        elif not isinstance(value, int) or isinstance(value, bool):
            raise TypeError(f"{where} = {value!r}: expected an integer ({self.name})")
        if not self.minimum <= value <= self.maximum:
            raise ValueError(f"{where} = {value!r} does not fit {self.name} ({self.minimum}..{self.maximum})")
        out += self.struct.pack(value)

    def decode(self, data: bytes, offset: int, where: str):
        end = offset + self.struct.size
        if end > len(data):
            raise _ShortPayload(where)
        return self.struct.unpack_from(data, offset)[0], end


class _Array:
    __slots__ = ("element", "length")

    def __init__(self, element, length: int):
        self.element = element
        self.length = length

    def encode(self, value, where: str, out: bytearray) -> None:
        if not isinstance(value, (tuple, list)) or len(value) != self.length:
            raise ValueError(f"{where}: expected a sequence of exactly {self.length} items, got {value!r}")
        for i, item in enumerate(value):
            self.element.encode(item, f"{where}[{i}]", out)

    def decode(self, data: bytes, offset: int, where: str):
        items = []
        for i in range(self.length):
            item, offset = self.element.decode(data, offset, f"{where}[{i}]")
            items.append(item)
        return tuple(items), offset


class _CountedArray:
    """Up to ``length`` elements, sent as a u8 count followed by the elements."""

    __slots__ = ("element", "length")

    def __init__(self, element, length: int):
        self.element = element
        self.length = length

    def encode(self, value, where: str, out: bytearray) -> None:
        if not isinstance(value, (tuple, list)) or len(value) > self.length:
            raise ValueError(f"{where}: expected a sequence of at most {self.length} items, got {value!r}")
        out.append(len(value))
        for i, item in enumerate(value):
            self.element.encode(item, f"{where}[{i}]", out)

    def decode(self, data: bytes, offset: int, where: str):
        if offset >= len(data):
            raise _ShortPayload(where)
        count = data[offset]
        if count > self.length:
            raise PayloadError(f"{where}: count {count} exceeds the maximum of {self.length}")
        offset += 1
        items = []
        for i in range(count):
            item, offset = self.element.decode(data, offset, f"{where}[{i}]")
            items.append(item)
        return tuple(items), offset


class _Record:
    """A struct or message: its dataclass and its fields' codecs, in order."""

    __slots__ = ("cls", "fields")

    def __init__(self, cls, fields):
        self.cls = cls
        self.fields = fields

    def encode(self, value, where: str, out: bytearray) -> None:
        if not isinstance(value, self.cls):
            raise TypeError(f"{where}: expected {self.cls.__name__}, got {type(value).__name__}")
        for name, codec in self.fields:
            codec.encode(getattr(value, name), f"{where}.{name}", out)

    def decode(self, data: bytes, offset: int, where: str):
        values = {}
        for name, codec in self.fields:
            values[name], offset = codec.decode(data, offset, f"{where}.{name}")
        return self.cls(**values), offset


class PayloadError(ValueError):
    """A payload does not match its message's layout."""


class _ShortPayload(PayloadError):
    def __init__(self, where: str):
        super().__init__(f"{where}: payload ends early")


def encode_payload(message) -> bytes:
    """Encode a message's fields (no frame). Raises ValueError/TypeError on out-of-range fields."""
    record = _RECORDS.get(type(message))
    if record is None:
        raise TypeError(f"{type(message).__name__} is not a SwarmTouch protocol message")
    out = bytearray()
    record.encode(message, type(message).__name__, out)
    return bytes(out)


def decode_payload(cls, payload: bytes):
    """Decode ``payload`` as message class ``cls``; raises PayloadError if the size is wrong."""
    record = _RECORDS[cls]
    message, end = record.decode(payload, 0, cls.__name__)
    if end != len(payload):
        raise PayloadError(f"{cls.__name__}: {len(payload) - end} bytes left over after the last field")
    return message


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), as AVR's ``_crc_xmodem_update``."""
    return binascii.crc_hqx(data, crc)


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: the result has no zero byte."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of :func:`cobs_encode`; raises FrameError(BAD_COBS) on an invalid encoding."""
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise FrameError(DropReason.BAD_COBS, "zero byte inside a COBS frame")
        end = i + code
        if end > n:
            raise FrameError(DropReason.BAD_COBS, f"COBS block of {code - 1} bytes runs past the frame end")
        out += data[i + 1 : end]
        i = end
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


@dataclass(frozen=True)
class Frame:
    """A good frame: its sequence number, the decoded message and the schema hash it carried."""

    seq: int
    message: object
    schema_hash: int


class FrameError(ValueError):
    """A frame that must be dropped, with the :class:`DropReason`.

    ``peer_schema_hash`` is set for ``BAD_SCHEMA``: the hash the peer was built with.
    """

    def __init__(self, reason: "DropReason", detail: str, peer_schema_hash: int | None = None):
        super().__init__(f"{reason.name}: {detail}")
        self.reason = reason
        self.detail = detail
        self.peer_schema_hash = peer_schema_hash


@dataclass(frozen=True)
class Dropped:
    """A frame the decoder dropped, why, and its raw (still COBS-encoded) bytes."""

    reason: "DropReason"
    detail: str
    raw: bytes
    peer_schema_hash: int | None = None


def encode_frame(message, seq: int) -> bytes:
    """Encode ``message`` as a complete wire frame: ``00 COBS(header payload crc) 00``.

    The leading delimiter ends any garbage the receiver may hold, so this frame is never merged
    with noise that came before it on a lossy link.
    """
    if not 0 <= seq <= 255:
        raise ValueError(f"seq = {seq} must be 0..255")
    schema = UNIVERSAL_SCHEMA_HASH if message.UNIVERSAL else SCHEMA_HASH
    raw = _HEADER.pack(schema, seq, message.MSG_ID) + encode_payload(message)
    raw += _CRC.pack(crc16(raw))
    return b"\x00" + cobs_encode(raw) + b"\x00"


def decode_frame(encoded: bytes) -> Frame:
    """Decode one COBS-encoded frame (delimiters removed); raises :class:`FrameError`."""
    if len(encoded) > MAX_ENCODED_FRAME_BYTES:
        raise FrameError(DropReason.OVERSIZE, f"{len(encoded)} bytes, the largest frame is {MAX_ENCODED_FRAME_BYTES}")
    raw = cobs_decode(encoded)
    if len(raw) < FRAME_OVERHEAD_BYTES:
        raise FrameError(DropReason.BAD_LENGTH, f"{len(raw)} bytes is shorter than a frame ({FRAME_OVERHEAD_BYTES})")
    (crc,) = _CRC.unpack_from(raw, len(raw) - FRAME_CRC_BYTES)
    body = raw[: -FRAME_CRC_BYTES]
    if crc16(body) != crc:
        raise FrameError(DropReason.BAD_CRC, f"CRC 0x{crc:04X} does not match 0x{crc16(body):04X}")
    schema, seq, msg_id = _HEADER.unpack_from(body, 0)
    if schema == UNIVERSAL_SCHEMA_HASH:
        table = UNIVERSAL_BY_ID
    elif schema == SCHEMA_HASH:
        table = MESSAGES_BY_ID
    else:
        raise FrameError(
            DropReason.BAD_SCHEMA,
            f"peer speaks protocol schema 0x{schema:08X}, this side 0x{SCHEMA_HASH:08X}",
            peer_schema_hash=schema,
        )
    cls = table.get(msg_id)
    if cls is None:
        raise FrameError(DropReason.UNKNOWN_ID, f"no message has id 0x{msg_id:02X}")
    try:
        message = decode_payload(cls, body[FRAME_HEADER_BYTES:])
    except PayloadError as exc:
        raise FrameError(DropReason.BAD_LENGTH, str(exc)) from None
    return Frame(seq, message, schema)


class FrameDecoder:
    """Turns a byte stream into frames, resynchronising at every 0x00 delimiter.

    ``feed`` never raises on any input: each complete frame comes out as :class:`Frame` or
    :class:`Dropped`, and ``counters`` counts them by outcome (``"ok"`` and each
    :class:`DropReason` name in lower case). Empty frames (repeated delimiters) are ignored.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self._overflowed = 0
        self.counters: dict[str, int] = {"ok": 0}
        self.counters.update({r.name.lower(): 0 for r in DropReason if r != DropReason.NONE})

    def feed(self, data: bytes) -> list:
        """Consume ``data``; return the frames (and drops) it completed, in order."""
        events: list = []
        start = 0
        n = len(data)
        while start <= n:
            end = data.find(0, start)
            piece = data[start:] if end < 0 else data[start:end]
            if self._overflowed:
                self._overflowed += len(piece)
            elif len(self._buffer) + len(piece) > MAX_ENCODED_FRAME_BYTES:
                self._overflowed = len(self._buffer) + len(piece)
                self._buffer.clear()
            else:
                self._buffer += piece
            if end < 0:
                break
            events.extend(self._complete())
            start = end + 1
        return events

    def _complete(self) -> list:
        if self._overflowed:
            size, self._overflowed = self._overflowed, 0
            return [self._drop(FrameError(DropReason.OVERSIZE, f"{size} bytes before a delimiter"), b"")]
        if not self._buffer:
            return []
        raw = bytes(self._buffer)
        self._buffer.clear()
        try:
            frame = decode_frame(raw)
        except FrameError as exc:
            return [self._drop(exc, raw)]
        self.counters["ok"] += 1
        return [frame]

    def _drop(self, exc: FrameError, raw: bytes) -> Dropped:
        self.counters[exc.reason.name.lower()] += 1
        return Dropped(exc.reason, exc.detail, raw, exc.peer_schema_hash)


_HEADER = struct.Struct("<IBB")
_CRC = struct.Struct("<H")
