"""Emit the firmware's C++ protocol header from the spec model.

The header is self-contained (only libc headers, avr-libc on the board), needs no heap and no
exceptions, and builds with avr-gcc 5.4 in ``-std=gnu++11`` and with the host's g++.
"""

from __future__ import annotations

from pathlib import Path

from .model import (
    FRAME_CRC_BYTES,
    FRAME_HEADER_BYTES,
    FRAME_OVERHEAD_BYTES,
    SCALARS,
    UNIVERSAL_SCHEMA_HASH,
    Field,
    MessageDef,
    Spec,
)

RUNTIME = (Path(__file__).parent / "templates" / "cpp_runtime.h").read_text()


def _ctype_for(value: int) -> str:
    return "uint8_t" if value <= 0xFF else "uint16_t" if value <= 0xFFFF else "uint32_t"


def _literal(value: int) -> str:
    return f"{value}UL" if value > 0xFFFF else str(value)


def _member(f: Field) -> list[str]:
    doc = f"  ///< {f.doc}" if f.doc else ""
    element = SCALARS[f.type.element].ctype if f.type.element in SCALARS else f.type.element
    if f.type.kind == "array":
        return [f"  {element} {f.name}[{f.type.length}];{doc}"]
    if f.type.kind == "vararray":
        return [f"  uint8_t {f.name}_count;  ///< number of valid {f.name} (0..{f.type.length})",
                f"  {element} {f.name}[{f.type.length}];{doc}"]
    return [f"  {element} {f.name};{doc}"]


def _write_stmt(expr: str, element: str) -> str:
    return f"w.{element}({expr});" if element in SCALARS else f"write(w, {expr});"


def _read_stmt(target: str, element: str) -> str:
    return f"{target} = r.{element}();" if element in SCALARS else f"read(r, {target});"


def _write_fields(fields: tuple[Field, ...], obj: str) -> list[str]:
    lines = []
    for f in fields:
        e = f.type.element
        if f.type.kind == "array":
            lines.append(f"  for (uint8_t i = 0; i < {f.type.length}; ++i) {_write_stmt(f'{obj}.{f.name}[i]', e)}")
        elif f.type.kind == "vararray":
            lines.append(f"  const uint8_t {f.name}_n = {obj}.{f.name}_count <= {f.type.length} ? {obj}.{f.name}_count : {f.type.length};")
            lines.append(f"  w.u8({f.name}_n);")
            lines.append(f"  for (uint8_t i = 0; i < {f.name}_n; ++i) {_write_stmt(f'{obj}.{f.name}[i]', e)}")
        else:
            lines.append(f"  {_write_stmt(f'{obj}.{f.name}', e)}")
    return lines


def _read_fields(fields: tuple[Field, ...], obj: str) -> list[str]:
    lines = []
    for f in fields:
        e = f.type.element
        if f.type.kind == "array":
            lines.append(f"  for (uint8_t i = 0; i < {f.type.length}; ++i) {_read_stmt(f'{obj}.{f.name}[i]', e)}")
        elif f.type.kind == "vararray":
            lines.append(f"  {obj}.{f.name}_count = r.u8();")
            lines.append(f"  if ({obj}.{f.name}_count > {f.type.length}) return false;")
            lines.append(f"  for (uint8_t i = 0; i < {obj}.{f.name}_count; ++i) {_read_stmt(f'{obj}.{f.name}[i]', e)}")
        else:
            lines.append(f"  {_read_stmt(f'{obj}.{f.name}', e)}")
    return lines


def _equality(name: str, fields: tuple[Field, ...]) -> list[str]:
    lines = [f"inline bool operator==(const {name}& a, const {name}& b) {{"]
    if not fields:
        lines += ["  (void)a;", "  (void)b;"]
    for f in fields:
        if f.type.kind == "array":
            lines.append(f"  for (uint8_t i = 0; i < {f.type.length}; ++i) if (!(a.{f.name}[i] == b.{f.name}[i])) return false;")
        elif f.type.kind == "vararray":
            lines.append(f"  if (a.{f.name}_count != b.{f.name}_count) return false;")
            lines.append(f"  for (uint8_t i = 0; i < a.{f.name}_count && i < {f.type.length}; ++i) if (!(a.{f.name}[i] == b.{f.name}[i])) return false;")
        else:
            lines.append(f"  if (!(a.{f.name} == b.{f.name})) return false;")
    lines += ["  return true;", "}", f"inline bool operator!=(const {name}& a, const {name}& b) {{ return !(a == b); }}", ""]
    return lines


def _message(m: MessageDef) -> list[str]:
    lines = [f"/// {m.doc}" if m.doc else "///", f"struct {m.name} {{"]
    lines.append(f"  enum : uint8_t {{ ID = 0x{m.id:02X}, MIN_SIZE = {m.min_size}, MAX_SIZE = {m.max_size}, UNIVERSAL = {int(m.universal)} }};")
    for f in m.fields:
        lines += _member(f)
    lines += ["};", ""]
    lines += [f"/// Encode the payload of @p m into @p out (at least {m.name}::MAX_SIZE bytes); returns its length.",
              f"inline uint8_t encode(const {m.name}& m, uint8_t* out) {{"]
    lines += ["  detail::Writer w = {out};"] if m.fields else ["  (void)m;", "  (void)out;", "  return 0;", "}", ""]
    if m.fields:
        lines += _write_fields(m.fields, "m")
        lines += ["  return static_cast<uint8_t>(w.p - out);", "}", ""]
    lines += [f"/// Decode a {m.name} payload; false when its size does not match the layout.",
              f"inline bool decode(const uint8_t* data, uint8_t n, {m.name}& m) {{",
              "  detail::Reader r = {data, data + n, true};"]
    lines += _read_fields(m.fields, "m") if m.fields else ["  (void)m;"]
    lines += ["  return r.done();", "}", ""]
    lines += _equality(m.name, m.fields)
    return lines


def _dispatch(spec: Spec, direction: str) -> list[str]:
    def cases(messages):
        out = []
        for m in messages:
            if m.direction != direction:
                continue
            out += [f"      case {m.name}::ID: {{",
                    f"        {m.name} m;",
                    "        if (!decode(f.payload, f.payload_len, m)) return DropReason::BAD_LENGTH;",
                    "        handler.on(f, m);",
                    "        return DropReason::NONE;",
                    "      }"]
        return out

    who = "the glove" if direction == "to_glove" else "the host"
    lines = [f"/// Decode the payload of a checked frame sent to {who} and call handler.on(frame, message).",
             "/// Returns DropReason::NONE, or UNKNOWN_ID / BAD_LENGTH when the frame must be dropped.",
             "template <class Handler>",
             f"inline DropReason dispatch_{direction}(const FrameView& f, Handler& handler) {{",
             "  if (f.schema_hash == UNIVERSAL_SCHEMA_HASH) {",
             "    switch (f.msg_id) {"]
    lines += cases(spec.universal)
    lines += ["      default:", "        return DropReason::UNKNOWN_ID;", "    }", "  }",
              "  if (f.schema_hash != SCHEMA_HASH) return DropReason::BAD_SCHEMA;",
              "  switch (f.msg_id) {"]
    lines += [line[2:] for line in cases(spec.messages)]
    lines += ["    default:", "      return DropReason::UNKNOWN_ID;", "  }", "}", ""]
    return lines


def emit(spec: Spec, banner: str) -> str:
    """Return the text of ``firmware/glove/include/swarmtouch_protocol.h``."""
    c = spec.constants
    major, minor, patch = spec.firmware_version
    out = [f"// {line}".rstrip() for line in banner.splitlines()]
    out += [
        "/// @file",
        f"/// SwarmTouch glove protocol (generated from protocol/{spec.source}): constants, pattern tables,",
        "/// message structs with encode/decode, COBS + CRC-16 framing and typed dispatch.",
        "#ifndef SWARMTOUCH_PROTOCOL_H",
        "#define SWARMTOUCH_PROTOCOL_H",
        "",
        "#include <stddef.h>",
        "#include <stdint.h>",
        "#include <string.h>",
        "",
        "#ifdef __AVR__",
        "#include <avr/pgmspace.h>",
        "#include <util/crc16.h>",
        "#define SWARMTOUCH_PROGMEM PROGMEM",
        "#define SWARMTOUCH_MEMCPY_P memcpy_P",
        "#else",
        "#define SWARMTOUCH_PROGMEM",
        "#define SWARMTOUCH_MEMCPY_P memcpy",
        "#endif",
        "",
        "namespace swarmtouch {",
        "namespace proto {",
        "",
        "/// Hash of the spec this header was generated from; travels in every frame.",
        f"constexpr uint32_t SCHEMA_HASH = 0x{spec.schema_hash:08X}UL;",
        "/// Schema hash of the frozen universal messages (Identify, Identity).",
        f"constexpr uint32_t UNIVERSAL_SCHEMA_HASH = {UNIVERSAL_SCHEMA_HASH};",
        f"constexpr uint8_t PROTOCOL_VERSION = {spec.version};",
        f"constexpr uint8_t FIRMWARE_VERSION_MAJOR = {major};",
        f"constexpr uint8_t FIRMWARE_VERSION_MINOR = {minor};",
        f"constexpr uint8_t FIRMWARE_VERSION_PATCH = {patch};",
        "",
        "/// @name Constants from the spec",
        "///@{",
    ]
    out += [f"constexpr {_ctype_for(v)} {k.upper()} = {_literal(v)};" for k, v in c.items()]
    out += [
        "///@}",
        "",
        "/// @name Frame sizes in bytes",
        "///@{",
        f"constexpr uint8_t FRAME_HEADER_BYTES = {FRAME_HEADER_BYTES};",
        f"constexpr uint8_t FRAME_CRC_BYTES = {FRAME_CRC_BYTES};",
        f"constexpr uint8_t FRAME_OVERHEAD_BYTES = {FRAME_OVERHEAD_BYTES};",
        f"constexpr uint8_t MAX_PAYLOAD_BYTES = {spec.max_payload_bytes};",
        f"constexpr uint8_t MAX_FRAME_BYTES = {spec.max_frame_bytes};",
        f"constexpr uint8_t MAX_ENCODED_FRAME_BYTES = {spec.max_encoded_frame_bytes};",
        "/// A frame on the wire: leading delimiter, COBS bytes, trailing delimiter.",
        f"constexpr uint8_t MAX_WIRE_FRAME_BYTES = {spec.max_encoded_frame_bytes + 2};",
        "///@}",
        "",
        "/// UNO PWM pin of each motor; motor i drives finger i + 1 ("
        + ", ".join(f.name for f in spec.fingers) + ").",
        f"constexpr uint8_t MOTOR_PINS[{len(spec.fingers)}] = {{{', '.join(str(f.pin) for f in spec.fingers)}}};",
        "",
        "/// @name Intensity levels (values in Step::levels)",
        "///@{",
    ]
    out += [f"constexpr uint8_t LEVEL_{lv.name.upper()} = {lv.value};" for lv in spec.levels]
    n = len(spec.levels)
    out += [
        f"constexpr uint8_t LEVEL_COUNT = {n};",
        f"/// Nominal vibration frequency per level [Hz].",
        f"constexpr uint16_t LEVEL_FREQUENCY_HZ[{n}] = {{{', '.join(str(lv.frequency_hz) for lv in spec.levels)}}};",
        f"/// Default PWM duty per level (0-255), before per-motor calibration.",
        f"constexpr uint8_t LEVEL_DEFAULT_DUTY[{n}] = {{{', '.join(str(lv.default_duty) for lv in spec.levels)}}};",
        f"/// Pulse length per level in built-in patterns [ms].",
        f"constexpr uint16_t LEVEL_PULSE_MS[{n}] = {{{', '.join(str(lv.pulse_ms) for lv in spec.levels)}}};",
        "///@}",
        "",
    ]
    for e in spec.enums:
        out += [f"/// {e.doc}", f"enum class {e.name} : uint8_t {{"]
        out += [f"  {v.name} = {v.value},{('  ///< ' + v.doc) if v.doc else ''}" for v in e.values]
        out += ["};", ""]

    out += ["/// Built-in pattern ids; custom slot s plays as CUSTOM_PATTERN_BASE + s.", "namespace pattern_id {",
            "constexpr uint8_t NONE = 0;"]
    out += [f"constexpr uint8_t {p.name} = {p.id};  ///< {p.describe}" for p in spec.patterns]
    out += ["/// Pattern id reported in Status while a TestMotor command plays.", "constexpr uint8_t TEST_MOTOR = 255;",
            "}  // namespace pattern_id", ""]

    for s in spec.structs:
        out += [f"/// {s.doc}", f"struct {s.name} {{"]
        for f in s.fields:
            out += _member(f)
        out += ["};", ""]

    out += RUNTIME.splitlines()
    out.append("")

    for s in spec.structs:
        out += [f"inline void write(detail::Writer& w, const {s.name}& s) {{"] + _write_fields(s.fields, "s") + ["}", ""]
        out += [f"inline void read(detail::Reader& r, {s.name}& s) {{"] + _read_fields(s.fields, "s") + ["}", ""]
        out += _equality(s.name, s.fields)

    total_steps = sum(len(p.steps) for p in spec.patterns)
    out += [
        "/// A built-in pattern: its id and where its steps are in BUILTIN_STEPS.",
        "struct BuiltinPattern {",
        "  uint8_t id;",
        "  uint8_t first_step;",
        "  uint8_t step_count;",
        "};",
        "",
        f"constexpr uint8_t BUILTIN_PATTERN_COUNT = {len(spec.patterns)};",
        f"constexpr uint8_t BUILTIN_STEP_COUNT = {total_steps};",
        "",
        "/// Steps of every built-in pattern, in flash on the board.",
        f"static const Step BUILTIN_STEPS[{total_steps}] SWARMTOUCH_PROGMEM = {{",
    ]
    first = 0
    index_rows = []
    for p in spec.patterns:
        out.append(f"    // {p.name}: {p.describe}")
        for s in p.steps:
            out.append(f"    {{{{{', '.join(map(str, s.levels))}}}, {s.duration_ms}, {s.gap_ms}}},")
        index_rows.append(f"    {{pattern_id::{p.name}, {first}, {len(p.steps)}}},")
        first += len(p.steps)
    out += ["};", "", f"static const BuiltinPattern BUILTIN_PATTERNS[{len(spec.patterns)}] SWARMTOUCH_PROGMEM = {{"]
    out += index_rows
    out += [
        "};",
        "",
        "/// Look up built-in pattern @p id; false when there is none.",
        "static inline bool builtin_pattern(uint8_t id, BuiltinPattern& out) {",
        "  for (uint8_t i = 0; i < BUILTIN_PATTERN_COUNT; ++i) {",
        "    SWARMTOUCH_MEMCPY_P(&out, &BUILTIN_PATTERNS[i], sizeof out);",
        "    if (out.id == id) return true;",
        "  }",
        "  return false;",
        "}",
        "",
        "/// Copy built-in step @p index (BuiltinPattern::first_step + k) out of flash.",
        "static inline void builtin_step(uint8_t index, Step& out) {",
        "  SWARMTOUCH_MEMCPY_P(&out, &BUILTIN_STEPS[index], sizeof out);",
        "}",
        "",
    ]

    for m in spec.all_messages:
        out += _message(m)

    out += _dispatch(spec, "to_glove")
    out += _dispatch(spec, "to_host")
    commands = " || ".join(f"msg_id == {m.name}::ID" for m in spec.commands if not m.universal) or "false"
    out += ["/// Whether a message (schema SCHEMA_HASH) is a command: a request answered by Ack or Nack naming",
            "/// its frame (the spec's `reply` and `echo`). A command repeated within RETRY_WINDOW_MS is a",
            "/// retry: answer it again, do not execute it twice.",
            f"constexpr bool is_command(uint8_t msg_id) {{ return {commands}; }}", ""]
    out += ["}  // namespace proto", "}  // namespace swarmtouch", "", "#endif  // SWARMTOUCH_PROTOCOL_H", ""]
    return "\n".join(out)
