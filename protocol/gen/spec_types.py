"""The protocol spec's model: plain frozen dataclasses the parser builds and the emitters read.

:mod:`gen.model` parses and validates the spec into these (and re-exports them).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

#: Frame layout before COBS: schema hash, sequence number, message id, payload, CRC-16.
FRAME_HEADER_BYTES = 6
FRAME_CRC_BYTES = 2
FRAME_OVERHEAD_BYTES = FRAME_HEADER_BYTES + FRAME_CRC_BYTES
#: Schema hash carried by the frozen universal messages.
UNIVERSAL_SCHEMA_HASH = 0
#: Largest payload we allow: it must fit, with its frame, in one COBS block (254 bytes) and
#: comfortably in the UNO's 2 KB RAM.
MAX_PAYLOAD_LIMIT = 200


class SpecError(ValueError):
    """The protocol spec is invalid; the message says where and how to fix it."""


@dataclass(frozen=True)
class Scalar:
    """A fixed-size number on the wire (little endian)."""

    name: str
    size: int
    struct_char: str
    ctype: str
    minimum: float
    maximum: float
    is_float: bool = False


SCALARS: dict[str, Scalar] = {
    "u8": Scalar("u8", 1, "B", "uint8_t", 0, 0xFF),
    "u16": Scalar("u16", 2, "H", "uint16_t", 0, 0xFFFF),
    "u32": Scalar("u32", 4, "I", "uint32_t", 0, 0xFFFFFFFF),
    "i8": Scalar("i8", 1, "b", "int8_t", -0x80, 0x7F),
    "i16": Scalar("i16", 2, "h", "int16_t", -0x8000, 0x7FFF),
    "i32": Scalar("i32", 4, "i", "int32_t", -0x80000000, 0x7FFFFFFF),
    "f32": Scalar("f32", 4, "f", "float", -3.4028234663852886e38, 3.4028234663852886e38, True),
}


@dataclass(frozen=True)
class FieldType:
    """The type of a field: a scalar, a struct, a fixed array or a counted array of either.

    ``kind`` is ``"scalar"``, ``"struct"``, ``"array"`` (``length`` elements) or ``"vararray"``
    (a u8 count followed by up to ``length`` elements).
    """

    kind: str
    element: str  # scalar name or struct name
    length: int = 1

    @property
    def is_array(self) -> bool:
        return self.kind in ("array", "vararray")

    def spelling(self) -> str:
        """Canonical spelling used for hashing and documentation."""
        if self.kind == "array":
            return f"{self.element}[{self.length}]"
        if self.kind == "vararray":
            return f"{self.element}[<={self.length}]"
        return self.element


@dataclass(frozen=True)
class Field:
    """A named field of a message or struct."""

    name: str
    type: FieldType
    doc: str = ""
    echo: str = ""
    """In a reply: what the field repeats from its request (``frame.seq``, ``frame.msg_id`` or a
    request field's name); a reply whose echo fields differ answers another request."""


@dataclass(frozen=True)
class StructDef:
    """A struct used inside messages."""

    name: str
    fields: tuple[Field, ...]
    doc: str
    size: int


@dataclass(frozen=True)
class MessageDef:
    """A message: its id, direction and fields; ``universal`` ones travel with schema hash 0."""

    name: str
    id: int
    direction: str
    fields: tuple[Field, ...]
    doc: str
    universal: bool
    min_size: int
    max_size: int
    replies: tuple[str, ...] = ()
    """For a request (to_glove): the messages that answer it (empty: none, as for Heartbeat)."""

    @property
    def snake(self) -> str:
        return re.sub(r"(?<!^)(?=[A-Z])", "_", self.name).lower()


@dataclass(frozen=True)
class EnumValue:
    name: str
    value: int
    doc: str = ""


@dataclass(frozen=True)
class EnumDef:
    name: str
    doc: str
    values: tuple[EnumValue, ...]


@dataclass(frozen=True)
class Finger:
    number: int
    name: str
    pin: int


@dataclass(frozen=True)
class Level:
    name: str
    value: int
    frequency_hz: int
    default_duty: int
    pulse_ms: int


@dataclass(frozen=True)
class PatternStep:
    """A step expanded to what the firmware plays: a level per finger, on-time, silence."""

    levels: tuple[int, ...]
    duration_ms: int
    gap_ms: int


@dataclass(frozen=True)
class Pattern:
    id: int
    name: str
    state: str
    trend: str
    steps: tuple[PatternStep, ...]
    side: str = "none"

    @property
    def describe(self) -> str:
        """'contracted, decreasing' or 'contracted, left'."""
        return f"{self.state}, {self.side if self.side != 'none' else self.trend}"


@dataclass(frozen=True)
class Spec:
    """The whole validated protocol."""

    source: str
    name: str
    version: int
    firmware_version: tuple[int, int, int]
    constants: dict[str, int]
    fingers: tuple[Finger, ...]
    levels: tuple[Level, ...]
    patterns: tuple[Pattern, ...]
    enums: tuple[EnumDef, ...]
    structs: tuple[StructDef, ...]
    messages: tuple[MessageDef, ...]
    universal: tuple[MessageDef, ...]
    schema_hash: int = field(default=0)

    @property
    def all_messages(self) -> tuple[MessageDef, ...]:
        return self.universal + self.messages

    @property
    def max_payload_bytes(self) -> int:
        return max(m.max_size for m in self.all_messages)

    @property
    def max_frame_bytes(self) -> int:
        """Largest frame before COBS encoding."""
        return FRAME_OVERHEAD_BYTES + self.max_payload_bytes

    @property
    def max_encoded_frame_bytes(self) -> int:
        """Largest frame after COBS encoding, without delimiters (one code byte per 254)."""
        n = self.max_frame_bytes
        return n + (n + 253) // 254

    def message(self, name: str) -> MessageDef:
        return next(m for m in self.all_messages if m.name == name)

    @property
    def commands(self) -> tuple[MessageDef, ...]:
        """Requests answered by a reply that names their frame (Ack/Nack): executing one twice is
        wrong, so the firmware answers a retry within ``retry_window_ms`` without executing it."""
        return tuple(m for m in self.all_messages if any(
            f.echo == "frame.seq" for r in m.replies for f in self.message(r).fields))

    def struct(self, name: str) -> StructDef:
        return next(s for s in self.structs if s.name == name)

    def enum(self, name: str) -> EnumDef:
        return next(e for e in self.enums if e.name == name)
