"""Parse and validate the SwarmTouch protocol spec into the model the emitters share.

The model is plain frozen dataclasses (:mod:`gen.spec_types`, re-exported here). Every check
raises :class:`SpecError` with the place in the spec and what to change, so a bad edit is caught
before any code is generated.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from pathlib import Path

from .spec_types import (  # noqa: F401  (re-exported: the emitters and tests read the model from here)
    FRAME_CRC_BYTES,
    FRAME_HEADER_BYTES,
    FRAME_OVERHEAD_BYTES,
    MAX_PAYLOAD_LIMIT,
    SCALARS,
    UNIVERSAL_SCHEMA_HASH,
    EnumDef,
    EnumValue,
    Field,
    FieldType,
    Finger,
    Level,
    MessageDef,
    Pattern,
    PatternStep,
    Scalar,
    Spec,
    SpecError,
    StructDef,
)

def _require(table: dict, key: str, where: str, kind: type | tuple[type, ...]):
    if key not in table:
        raise SpecError(f"{where}: missing key '{key}'")
    value = table[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is int:
        raise SpecError(f"{where}.{key}: expected {getattr(kind, '__name__', kind)}, got {value!r}")
    return value


def _identifier(name: str, where: str, style: str) -> str:
    patterns = {
        "Camel": r"^[A-Z][A-Za-z0-9]*$",
        "snake": r"^[a-z][a-z0-9_]*$",
        "UPPER": r"^[A-Z][A-Z0-9_]*$",
    }
    if not re.match(patterns[style], name):
        raise SpecError(f"{where}: '{name}' is not a valid {style} identifier")
    return name


def _parse_type(text: str, where: str, constants: dict[str, int], structs: dict[str, StructDef]) -> FieldType:
    m = re.fullmatch(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[\s*(<=)?\s*([A-Za-z0-9_]+)\s*\])?\s*", text)
    if not m:
        raise SpecError(f"{where}: cannot parse type '{text}' (use e.g. u8, u16[4], Step[<=max_steps])")
    element, variable, length_text = m.groups()
    if element not in SCALARS and element not in structs:
        known = ", ".join(list(SCALARS) + list(structs))
        raise SpecError(f"{where}: unknown type '{element}' (known: {known}; define structs before use)")
    if length_text is None:
        return FieldType("scalar" if element in SCALARS else "struct", element)
    if length_text.isdigit():
        length = int(length_text)
    elif length_text in constants:
        length = constants[length_text]
    else:
        raise SpecError(f"{where}: array length '{length_text}' is neither a number nor a constant")
    if not 1 <= length <= 255:
        raise SpecError(f"{where}: array length {length} must be 1..255")
    return FieldType("vararray" if variable else "array", element, length)


def _element_size(ftype: FieldType, structs: dict[str, StructDef]) -> int:
    return SCALARS[ftype.element].size if ftype.element in SCALARS else structs[ftype.element].size


def _field_sizes(ftype: FieldType, structs: dict[str, StructDef]) -> tuple[int, int]:
    """(min, max) wire size of a field."""
    elem = _element_size(ftype, structs)
    if ftype.kind == "array":
        return elem * ftype.length, elem * ftype.length
    if ftype.kind == "vararray":
        return 1, 1 + elem * ftype.length
    return elem, elem


def _parse_fields(raw: list, where: str, constants, structs, allow_vararray: bool) -> tuple[Field, ...]:
    if not isinstance(raw, list):
        raise SpecError(f"{where}.fields: expected a list of {{ name, type }} tables")
    fields: list[Field] = []
    seen: set[str] = set()
    for i, entry in enumerate(raw):
        fw = f"{where}.fields[{i}]"
        name = _identifier(_require(entry, "name", fw, str), fw, "snake")
        if name in seen:
            raise SpecError(f"{fw}: duplicate field name '{name}'")
        seen.add(name)
        ftype = _parse_type(_require(entry, "type", fw, str), f"{fw} ({name})", constants, structs)
        if ftype.kind == "vararray":
            if not allow_vararray:
                raise SpecError(f"{fw} ({name}): counted arrays are allowed in messages only")
            if i != len(raw) - 1:
                raise SpecError(f"{fw} ({name}): a counted array must be the last field")
        unknown = set(entry) - {"name", "type", "doc", "echo"}
        if unknown:
            raise SpecError(f"{fw}: unknown keys {sorted(unknown)}")
        echo = entry.get("echo", "")
        if not isinstance(echo, str) or echo and not re.fullmatch(r"frame\.seq|frame\.msg_id|[a-z][a-z0-9_]*", echo):
            raise SpecError(f"{fw} ({name}).echo: {echo!r}: use \"frame.seq\", \"frame.msg_id\" or a request field's name")
        fields.append(Field(name, ftype, entry.get("doc", ""), echo))
    return tuple(fields)


def _parse_version(text: str, where: str) -> tuple[int, int, int]:
    m = re.fullmatch(r"(\d+)\.(\d+)\.(\d+)", text)
    if not m or any(int(p) > 255 for p in m.groups()):
        raise SpecError(f"{where}: '{text}' must be MAJOR.MINOR.PATCH with each part 0..255")
    return tuple(int(p) for p in m.groups())  # type: ignore[return-value]


def _parse_messages(raw, where, constants, structs, universal: bool) -> tuple[MessageDef, ...]:
    if not isinstance(raw, list) or not raw:
        raise SpecError(f"{where}: expected at least one [[{where}]] table")
    out: list[MessageDef] = []
    for i, entry in enumerate(raw):
        mw = f"{where}[{i}]"
        name = _identifier(_require(entry, "name", mw, str), mw, "Camel")
        mw = f"{where}[{i}] ({name})"
        msg_id = _require(entry, "id", mw, int)
        direction = _require(entry, "direction", mw, str)
        if direction not in ("to_glove", "to_host"):
            raise SpecError(f"{mw}.direction: must be 'to_glove' or 'to_host', not '{direction}'")
        if not 0 <= msg_id <= 0xFF:
            raise SpecError(f"{mw}.id: {msg_id} must be 0..255")
        if not universal:
            wanted = range(0x01, 0x80) if direction == "to_glove" else range(0x80, 0x100)
            if msg_id not in wanted:
                raise SpecError(
                    f"{mw}.id: 0x{msg_id:02X} is outside the {direction} range "
                    f"0x{wanted.start:02X}-0x{wanted.stop - 1:02X}"
                )
        fields = _parse_fields(entry.get("fields", []), mw, constants, structs, allow_vararray=True)
        sizes = [_field_sizes(f.type, structs) for f in fields]
        min_size = sum(s[0] for s in sizes)
        max_size = sum(s[1] for s in sizes)
        if max_size > MAX_PAYLOAD_LIMIT:
            raise SpecError(f"{mw}: payload up to {max_size} bytes exceeds the limit of {MAX_PAYLOAD_LIMIT}")
        if direction == "to_host":
            if "reply" in entry:
                raise SpecError(f"{mw}.reply: only requests (to_glove) have a reply; remove it")
            replies: tuple[str, ...] = ()
        else:
            if any(f.echo for f in fields):
                raise SpecError(f"{mw}: echo belongs on the fields of replies (to_host), not of requests")
            reply = _require(entry, "reply", mw, str)
            replies = tuple(r.strip() for r in reply.split("|")) if reply.strip() else ()
        out.append(MessageDef(name, msg_id, direction, fields, entry.get("doc", ""), universal, min_size, max_size,
                              replies))
    names = [m.name for m in out]
    ids = [m.id for m in out]
    for n in set(names):
        if names.count(n) > 1:
            raise SpecError(f"{where}: duplicate message name '{n}'")
    for j in set(ids):
        if ids.count(j) > 1:
            dup = [m.name for m in out if m.id == j]
            raise SpecError(f"{where}: duplicate message id 0x{j:02X} ({', '.join(dup)})")
    return tuple(out)


def _check_replies(messages: tuple[MessageDef, ...]) -> None:
    """Every reply names a to_host message, and every echo it carries exists in its request."""
    by_name = {m.name: m for m in messages}
    for m in messages:
        where = f"{'universal' if m.universal else 'messages'} ({m.name}).reply"
        for name in m.replies:
            reply = by_name.get(name)
            if reply is None or reply.direction != "to_host":
                replies = ", ".join(r.name for r in messages if r.direction == "to_host")
                raise SpecError(f"{where}: {name!r} is not a to_host message (one of {replies}, joined by |)")
            if reply.universal != m.universal:
                raise SpecError(f"{where}: {name!r}: universal requests get universal replies, others not")
            request_fields = {f.name: f.type for f in m.fields}
            for f in reply.fields:
                if f.echo and not f.echo.startswith("frame.") and request_fields.get(f.echo) != f.type:
                    raise SpecError(f"{where}: {name}.{f.name} echoes {f.echo!r}, which {m.name} lacks "
                                    f"(or has with another type)")


def _parse_patterns(raw, constants, fingers, levels) -> tuple[Pattern, ...]:
    level_by_name = {lv.name: lv for lv in levels}
    finger_numbers = {f.number for f in fingers}
    out: list[Pattern] = []
    for i, entry in enumerate(raw):
        pw = f"patterns[{i}]"
        name = _identifier(_require(entry, "name", pw, str), pw, "UPPER")
        pw = f"patterns[{i}] ({name})"
        pid = _require(entry, "id", pw, int)
        if not 1 <= pid < constants["custom_pattern_base"]:
            raise SpecError(f"{pw}.id: {pid} must be 1..{constants['custom_pattern_base'] - 1} (below custom_pattern_base)")
        state = _require(entry, "state", pw, str)
        trend = _require(entry, "trend", pw, str)
        if state not in ("contracted", "extended"):
            raise SpecError(f"{pw}.state: must be 'contracted' or 'extended', not '{state}'")
        if trend not in ("increasing", "constant", "decreasing"):
            raise SpecError(f"{pw}.trend: must be 'increasing', 'constant' or 'decreasing', not '{trend}'")
        side = entry.get("side", "none")
        if side not in ("left", "right", "none"):
            raise SpecError(f"{pw}.side: must be 'left', 'right' or 'none', not '{side}'")
        raw_steps = _require(entry, "steps", pw, list)
        if not 1 <= len(raw_steps) <= constants["max_steps"]:
            raise SpecError(f"{pw}: {len(raw_steps)} steps; a pattern has 1..max_steps ({constants['max_steps']})")
        steps: list[PatternStep] = []
        for j, s in enumerate(raw_steps):
            sw = f"{pw}.steps[{j}]"
            level_name = _require(s, "level", sw, str)
            if level_name not in level_by_name or level_by_name[level_name].value == 0:
                raise SpecError(f"{sw}.level: '{level_name}' is not a level (use {', '.join(l.name for l in levels[1:])})")
            level = level_by_name[level_name]
            numbers = _require(s, "fingers", sw, list)
            if not numbers or any(n not in finger_numbers for n in numbers) or len(set(numbers)) != len(numbers):
                raise SpecError(f"{sw}.fingers: {numbers} must be distinct finger numbers from {sorted(finger_numbers)}")
            duration = s.get("duration_ms", level.pulse_ms)
            gap = s.get("gap_ms", constants["gap_ms"])
            for key, value in (("duration_ms", duration), ("gap_ms", gap)):
                if not isinstance(value, int) or not 0 <= value <= 0xFFFF:
                    raise SpecError(f"{sw}.{key}: {value!r} must be an integer 0..65535 ms")
            if duration == 0:
                raise SpecError(f"{sw}.duration_ms: a step must vibrate for at least 1 ms")
            levels_per_finger = tuple(level.value if f.number in numbers else 0 for f in fingers)
            steps.append(PatternStep(levels_per_finger, duration, gap))
        out.append(Pattern(pid, name, state, trend, tuple(steps), side))
    for attr in ("id", "name"):
        values = [getattr(p, attr) for p in out]
        dups = {v for v in values if values.count(v) > 1}
        if dups:
            raise SpecError(f"patterns: duplicate {attr} {sorted(dups)}")
    return tuple(out)


def _parse_enums(raw: dict) -> tuple[EnumDef, ...]:
    out: list[EnumDef] = []
    for name, entry in raw.items():
        ew = f"enums.{_identifier(name, 'enums', 'Camel')}"
        values: list[EnumValue] = []
        for i, v in enumerate(_require(entry, "values", ew, list)):
            vw = f"{ew}.values[{i}]"
            vname = _identifier(_require(v, "name", vw, str), vw, "UPPER")
            value = _require(v, "value", vw, int)
            if not 0 <= value <= 255:
                raise SpecError(f"{vw}: value {value} must fit u8")
            values.append(EnumValue(vname, value, v.get("doc", "")))
        for attr in ("name", "value"):
            seen = [getattr(v, attr) for v in values]
            dups = {s for s in seen if seen.count(s) > 1}
            if dups:
                raise SpecError(f"{ew}: duplicate {attr} {sorted(dups)}")
        out.append(EnumDef(name, entry.get("doc", ""), tuple(values)))
    return tuple(out)


REQUIRED_CONSTANTS = (
    "uart_baud", "motor_count", "watchdog_timeout_ms", "heartbeat_period_ms", "gap_ms",
    "max_steps", "max_custom_patterns", "custom_pattern_base", "max_kick_ms", "retry_window_ms",
)
REQUIRED_ENUMS = ("NackReason", "DropReason", "EventKind", "CalibrationSource")
UNO_PWM_PINS = (3, 5, 6, 9, 10, 11)


def load(path: Path) -> Spec:
    """Read, validate and hash the spec at ``path``."""
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from exc
    return parse(raw, source=path.name)


def parse(raw: dict, source: str = "swarmtouch.toml") -> Spec:
    """Validate a spec already read from TOML."""
    proto = _require(raw, "protocol", "spec", dict)
    name = _require(proto, "name", "protocol", str)
    version = _require(proto, "version", "protocol", int)
    if not 0 <= version <= 255:
        raise SpecError("protocol.version: must be 0..255 (it travels as u8 in Identity)")
    fw_version = _parse_version(_require(proto, "firmware_version", "protocol", str), "protocol.firmware_version")

    constants = dict(_require(raw, "constants", "spec", dict))
    for key in REQUIRED_CONSTANTS:
        _require(constants, key, "constants", int)
    for key, value in constants.items():
        _identifier(key, "constants", "snake")
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise SpecError(f"constants.{key}: {value!r} must be a non-negative integer")
    if constants["custom_pattern_base"] + constants["max_custom_patterns"] > 255:
        raise SpecError("constants: custom_pattern_base + max_custom_patterns must stay below 255 (255 = TestMotor)")

    fingers = tuple(
        Finger(
            _require(f, "number", f"fingers[{i}]", int),
            _identifier(_require(f, "name", f"fingers[{i}]", str), f"fingers[{i}]", "snake"),
            _require(f, "pin", f"fingers[{i}]", int),
        )
        for i, f in enumerate(_require(raw, "fingers", "spec", list))
    )
    if len(fingers) != constants["motor_count"]:
        raise SpecError(f"fingers: {len(fingers)} listed but constants.motor_count = {constants['motor_count']}")
    if [f.number for f in fingers] != list(range(1, len(fingers) + 1)):
        raise SpecError("fingers: number them 1..motor_count in order")
    pins = [f.pin for f in fingers]
    if len(set(pins)) != len(pins) or any(p not in UNO_PWM_PINS for p in pins):
        raise SpecError(f"fingers: pins {pins} must be distinct UNO PWM pins {UNO_PWM_PINS}")

    levels = tuple(
        Level(
            _require(lv, "name", f"levels[{i}]", str),
            _require(lv, "value", f"levels[{i}]", int),
            _require(lv, "frequency_hz", f"levels[{i}]", int),
            _require(lv, "default_duty", f"levels[{i}]", int),
            _require(lv, "pulse_ms", f"levels[{i}]", int),
        )
        for i, lv in enumerate(_require(raw, "levels", "spec", list))
    )
    if [lv.value for lv in levels] != list(range(len(levels))) or levels[0].default_duty != 0:
        raise SpecError("levels: list them with values 0, 1, 2, ... in order, 0 being off with duty 0")
    if any(not 0 <= lv.default_duty <= 255 for lv in levels):
        raise SpecError("levels: default_duty must be 0..255")

    patterns = _parse_patterns(_require(raw, "patterns", "spec", list), constants, fingers, levels)
    enums = _parse_enums(_require(raw, "enums", "spec", dict))
    for required in REQUIRED_ENUMS:
        if required not in {e.name for e in enums}:
            raise SpecError(f"enums: the firmware needs enum '{required}'")

    structs: dict[str, StructDef] = {}
    for sname, entry in _require(raw, "structs", "spec", dict).items():
        sw = f"structs.{_identifier(sname, 'structs', 'Camel')}"
        sfields = _parse_fields(entry.get("fields", []), sw, constants, structs, allow_vararray=False)
        size = sum(_field_sizes(f.type, structs)[1] for f in sfields)
        structs[sname] = StructDef(sname, sfields, entry.get("doc", ""), size)

    messages = _parse_messages(_require(raw, "messages", "spec", list), "messages", constants, structs, False)
    universal = _parse_messages(_require(raw, "universal", "spec", list), "universal", constants, structs, True)
    clash = {m.name for m in messages} & {m.name for m in universal} | {m.name for m in messages} & set(structs)
    if clash:
        raise SpecError(f"messages: names {sorted(clash)} are used twice (messages, universal, structs)")

    _check_replies(universal + messages)

    unknown = set(raw) - {"protocol", "constants", "fingers", "levels", "patterns", "enums", "structs", "messages", "universal"}
    if unknown:
        raise SpecError(f"spec: unknown top-level tables {sorted(unknown)}")

    spec = Spec(
        source=source, name=name, version=version, firmware_version=fw_version, constants=constants,
        fingers=fingers, levels=levels, patterns=patterns, enums=enums, structs=tuple(structs.values()),
        messages=messages, universal=universal,
    )
    object.__setattr__(spec, "schema_hash", schema_hash(spec))
    return spec


def schema_hash(spec: Spec) -> int:
    """32-bit hash of everything that gives bytes their meaning.

    Covers message, struct and enum layouts (names, ids, field names and types), level values,
    the expanded pattern tables and the limits that bound arrays and ids. Docs, pins, baud rate
    and default duties are left out: changing them does not change how a frame reads.
    """
    canon = {
        "protocol": [spec.name, spec.version],
        "limits": {k: spec.constants[k] for k in ("motor_count", "max_steps", "max_custom_patterns", "custom_pattern_base", "max_kick_ms")},
        "levels": [[lv.name, lv.value] for lv in spec.levels],
        "patterns": [[p.id, p.name, [[list(s.levels), s.duration_ms, s.gap_ms] for s in p.steps]] for p in spec.patterns],
        "enums": [[e.name, [[v.name, v.value] for v in e.values]] for e in spec.enums],
        "structs": [[s.name, [[f.name, f.type.spelling()] for f in s.fields]] for s in spec.structs],
        "messages": [[m.name, m.id, m.direction, [[f.name, f.type.spelling(), f.echo] for f in m.fields], list(m.replies)]
                     for m in spec.messages],
    }
    digest = hashlib.sha256(json.dumps(canon, sort_keys=True, separators=(",", ":")).encode()).digest()
    value = int.from_bytes(digest[:4], "little")
    if value == UNIVERSAL_SCHEMA_HASH:
        raise SpecError("schema hash came out as 0, which is reserved for universal frames: bump protocol.version")
    return value
