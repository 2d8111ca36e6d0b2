"""Emit the host's Python protocol module from the spec model."""

from __future__ import annotations

from pathlib import Path

from .model import (
    FRAME_CRC_BYTES,
    FRAME_HEADER_BYTES,
    FRAME_OVERHEAD_BYTES,
    SCALARS,
    UNIVERSAL_SCHEMA_HASH,
    Field,
    FieldType,
    Spec,
)

RUNTIME = (Path(__file__).parent / "templates" / "python_runtime.py.in").read_text()


def _annotation(ftype: FieldType) -> str:
    base = "float" if ftype.element == "f32" else "int" if ftype.element in SCALARS else ftype.element
    if ftype.is_array:
        return f"tuple[{base}, ...]"
    return base


def _default(ftype: FieldType) -> str:
    if ftype.kind == "array":
        zero = "0.0" if ftype.element == "f32" else "0" if ftype.element in SCALARS else f"{ftype.element}()"
        return f"({', '.join([zero] * ftype.length)},)"
    if ftype.kind == "vararray":
        return "()"
    if ftype.kind == "struct":
        return f"field(default_factory={ftype.element})"
    return "0.0" if ftype.element == "f32" else "0"


def _codec(ftype: FieldType) -> str:
    element = f"_{ftype.element.upper()}" if ftype.element in SCALARS else f"_RECORD_{ftype.element}"
    if ftype.kind == "array":
        return f"_Array({element}, {ftype.length})"
    if ftype.kind == "vararray":
        return f"_CountedArray({element}, {ftype.length})"
    return element


def _docstring(doc: str, fields: tuple[Field, ...], indent: str) -> list[str]:
    lines = [f'{indent}"""{doc or "(no description)"}']
    if fields:
        lines += ["", f"{indent}Attributes", f"{indent}----------"]
        for f in fields:
            lines.append(f"{indent}{f.name} : {f.type.spelling()}")
            if f.doc:
                lines.append(f"{indent}    {f.doc[0].upper() + f.doc[1:]}.")
    lines.append(f'{indent}"""')
    return lines


def _dataclass(name: str, doc: str, fields: tuple[Field, ...], class_vars: list[str]) -> list[str]:
    lines = ["@dataclass(frozen=True)", f"class {name}:"]
    lines += _docstring(doc, fields, "    ")
    if class_vars:
        lines.append("")
        lines += [f"    {v}" for v in class_vars]
    if fields:
        lines.append("")
    for f in fields:
        lines.append(f"    {f.name}: {_annotation(f.type)} = {_default(f.type)}")
    return lines + ["", ""]


def _tuple(items) -> str:
    """Python source of a tuple of already-rendered items: ``()``, ``(a,)``, ``(a, b)``."""
    items = list(items)
    return f"({items[0]},)" if len(items) == 1 else f"({', '.join(items)})"


def emit(spec: Spec, banner: str) -> str:
    """Return the text of ``host/swarmtouch/protocol.py``."""
    c = spec.constants
    out: list[str] = [f"# {line}".rstrip() for line in banner.splitlines()]
    out += [
        '"""SwarmTouch glove protocol: constants, pattern tables, messages and framing (generated).',
        "",
        f"Generated from ``protocol/{spec.source}``; edit the spec and run ``make generate``.",
        "Frames on the wire: ``00 COBS(schema_hash:u32 seq:u8 msg_id:u8 payload crc16:u16) 00``,",
        "little endian, CRC-16/CCITT-FALSE over everything before the CRC.",
        '"""',
        "",
        "from __future__ import annotations",
        "",
        "import binascii",
        "import enum",
        "import struct",
        "from dataclasses import dataclass" + (", field" if any(
            f.type.kind == "struct" for m in list(spec.structs) + list(spec.all_messages) for f in m.fields) else ""),
        "from typing import ClassVar",
        "",
        f'SPEC_SOURCE = "protocol/{spec.source}"',
        f"SCHEMA_HASH = 0x{spec.schema_hash:08X}",
        f"UNIVERSAL_SCHEMA_HASH = {UNIVERSAL_SCHEMA_HASH}",
        f"PROTOCOL_VERSION = {spec.version}",
        f"FIRMWARE_VERSION = {spec.firmware_version!r}",
        "",
        "# Constants from the spec.",
    ]
    out += [f"{k.upper()} = {v}" for k, v in c.items()]
    out += [
        "",
        "# Frame sizes (bytes).",
        f"FRAME_HEADER_BYTES = {FRAME_HEADER_BYTES}",
        f"FRAME_CRC_BYTES = {FRAME_CRC_BYTES}",
        f"FRAME_OVERHEAD_BYTES = {FRAME_OVERHEAD_BYTES}",
        f"MAX_PAYLOAD_BYTES = {spec.max_payload_bytes}",
        f"MAX_FRAME_BYTES = {spec.max_frame_bytes}",
        f"MAX_ENCODED_FRAME_BYTES = {spec.max_encoded_frame_bytes}",
        "",
        "",
        "@dataclass(frozen=True)",
        "class Finger:",
        '    """A finger of the right hand (1 = thumb .. 5 = little) and its motor\'s UNO pin."""',
        "",
        "    number: int",
        "    name: str",
        "    pin: int",
        "",
        "",
        "@dataclass(frozen=True)",
        "class Level:",
        '    """An intensity level: nominal vibration frequency, default PWM duty, pulse length."""',
        "",
        "    name: str",
        "    value: int",
        "    frequency_hz: int",
        "    default_duty: int",
        "    pulse_ms: int",
        "",
        "",
        "FINGERS: tuple[Finger, ...] = (",
    ]
    out += [f"    Finger({f.number}, {f.name!r}, {f.pin})," for f in spec.fingers]
    out += [")", "", "LEVELS: tuple[Level, ...] = ("]
    out += [f"    Level({lv.name!r}, {lv.value}, {lv.frequency_hz}, {lv.default_duty}, {lv.pulse_ms})," for lv in spec.levels]
    out += [")", "", "", "class LevelValue(enum.IntEnum):", '    """Level values as they travel in a Step."""', ""]
    out += [f"    {lv.name.upper()} = {lv.value}" for lv in spec.levels]
    out += ["", ""]

    for e in spec.enums:
        out += [f"class {e.name}(enum.IntEnum):", f'    """{e.doc}"""', ""]
        for v in e.values:
            out.append(f"    {v.name} = {v.value}")
            if v.doc:
                out.append(f'    """{v.doc[0].upper() + v.doc[1:]}."""')
        out += ["", ""]

    out += ["class PatternId(enum.IntEnum):", '    """Built-in pattern ids; custom slot s plays as ``CUSTOM_PATTERN_BASE + s``."""', "", "    NONE = 0"]
    out += [f"    {p.name} = {p.id}" for p in spec.patterns]
    out += ["", ""]

    for s in spec.structs:
        out += _dataclass(s.name, s.doc, s.fields, [])

    out += [
        "@dataclass(frozen=True)",
        "class BuiltinPattern:",
        '    """A built-in pattern as the firmware plays it: formation state, trend, steps, and the side',
        '    the obstacles pushed the formation to ("none" for the paper\'s six)."""',
        "",
        "    id: int",
        "    name: str",
        "    state: str",
        "    trend: str",
        "    steps: tuple[Step, ...]",
        '    side: str = "none"',
        "",
        "",
        "BUILTIN_PATTERNS: dict[str, BuiltinPattern] = {",
    ]
    for p in spec.patterns:
        steps = ", ".join(f"Step({s.levels!r}, {s.duration_ms}, {s.gap_ms})" for s in p.steps)
        side = "" if p.side == "none" else f", {p.side!r}"
        out.append(f"    {p.name!r}: BuiltinPattern({p.id}, {p.name!r}, {p.state!r}, {p.trend!r}, ({steps},){side}),")
    out += ["}", "", ""]

    for m in spec.all_messages:
        class_vars = [
            f"MSG_ID: ClassVar[int] = 0x{m.id:02X}",
            f'DIRECTION: ClassVar[str] = "{m.direction}"',
            f"UNIVERSAL: ClassVar[bool] = {m.universal}",
        ]
        out += _dataclass(m.name, m.doc, m.fields, class_vars)

    out += RUNTIME.splitlines()
    out += ["", ""]
    for name, scalar in SCALARS.items():
        minimum = repr(float(scalar.minimum)) if scalar.is_float else str(int(scalar.minimum))
        maximum = repr(float(scalar.maximum)) if scalar.is_float else str(int(scalar.maximum))
        flag = ", True" if scalar.is_float else ""
        out.append(f'_{name.upper()} = _Scalar("{name}", "{scalar.struct_char}", {minimum}, {maximum}{flag})')
    out.append("")
    for s in list(spec.structs) + list(spec.all_messages):
        fields = ", ".join(f'("{f.name}", {_codec(f.type)})' for f in s.fields)
        out.append(f"_RECORD_{s.name} = _Record({s.name}, ({fields}{',' if len(s.fields) == 1 else ''}))")
    out += ["", "_RECORDS = {"]
    out += [f"    {s.name}: _RECORD_{s.name}," for s in list(spec.structs) + list(spec.all_messages)]
    out += [
        "}",
        "",
        "MESSAGES_BY_ID: dict[int, type] = {",
    ]
    out += [f"    0x{m.id:02X}: {m.name}," for m in spec.messages]
    out += ["}", "", "UNIVERSAL_BY_ID: dict[int, type] = {"]
    out += [f"    0x{m.id:02X}: {m.name}," for m in spec.universal]
    out += ["}", "", "MESSAGES_BY_NAME: dict[str, type] = {"]
    out += [f'    "{m.name}": {m.name},' for m in spec.all_messages]
    out += ["}", ""]
    requests = [m for m in spec.all_messages if m.direction == "to_glove"]
    out += ["# Which messages answer each request (spec: `reply`); empty: none.",
            "REPLIES: dict[type, tuple[type, ...]] = {"]
    out += [f"    {m.name}: {_tuple(m.replies)}," for m in requests]
    out += ["}", "", "# Fields of each reply that repeat its request (spec: `echo`), as (field, source).",
            "REPLY_ECHOES: dict[type, tuple[tuple[str, str], ...]] = {"]
    for m in spec.all_messages:
        echoes = [(f.name, f.echo) for f in m.fields if f.echo]
        if echoes:
            out.append(f"    {m.name}: {_tuple(_tuple(repr(x) for x in pair) for pair in echoes)},")
    out += ["}", "", "# Requests whose reply names their frame (Ack/Nack): never executed twice, see RETRY_WINDOW_MS.",
            f"COMMANDS: frozenset[type] = frozenset({{{', '.join(m.name for m in spec.commands)}}})", ""]
    return "\n".join(out)
