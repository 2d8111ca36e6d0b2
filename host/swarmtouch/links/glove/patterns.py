"""Tactile patterns by name, and custom patterns read from TOML for the glove's RAM slots.

A custom pattern file uses the spec's own shape (``protocol/swarmtouch.toml``), so a built-in
pattern can be copied and edited::

    [[patterns]]
    slot = 0                    # 0 .. MAX_CUSTOM_PATTERNS-1; plays as pattern id 32 + slot
    name = "EI-stronger"        # for people; the glove only knows the slot
    steps = [
        { fingers = [3], level = "mid" },                        # the level's pulse_ms, then gap_ms
        { fingers = [2, 4], level = "mid", duration_ms = 250 },
        { fingers = [1, 5], level = "high", gap_ms = 400 },
        { levels = ["off", "low", "mid", "low", "off"], duration_ms = 150, gap_ms = 0 },
    ]
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from swarmtouch.protocol import (
    BUILTIN_PATTERNS,
    CUSTOM_PATTERN_BASE,
    FINGERS,
    GAP_MS,
    LEVELS,
    MAX_CUSTOM_PATTERNS,
    MAX_STEPS,
    MOTOR_COUNT,
    PatternId,
    Step,
)

_LEVELS_BY_NAME = {level.name: level for level in LEVELS}
_LEVEL_NAMES = {level.value: level.name for level in LEVELS}


class PatternFileError(ValueError):
    """A custom pattern file is malformed; the message says where and how to fix it."""


def custom_pattern_id(slot: int) -> int:
    """The pattern id a custom slot plays as (``CUSTOM_PATTERN_BASE + slot``)."""
    if not isinstance(slot, int) or isinstance(slot, bool) or not 0 <= slot < MAX_CUSTOM_PATTERNS:
        raise ValueError(f"custom slot {slot!r}: expected 0..{MAX_CUSTOM_PATTERNS - 1}")
    return CUSTOM_PATTERN_BASE + slot


def pattern_id(pattern: str | int) -> int:
    """The one parser of pattern names, for configs, the command line and the link.

    A pattern is written as :func:`pattern_name` prints it in logs: a built-in name (``"EI"``;
    any case), ``"custom0"`` .. ``"custom3"`` for a custom slot, ``"none"``, or an id
    (``PatternId.EI``, ``5``, ``"5"``). The old config spelling ``"custom:N"`` is refused with the
    spelling to write instead.

    Raises
    ------
    ValueError
        Naming the valid names; for ``"custom:N"``, saying to write ``"customN"``.
    """
    if isinstance(pattern, str):
        name = pattern.strip().upper()
        if name == "NONE":
            return PatternId.NONE
        if name in BUILTIN_PATTERNS:
            return PatternId(BUILTIN_PATTERNS[name].id)
        slot = name.removeprefix("CUSTOM")
        if slot != name and slot.startswith(":") and slot[1:].isdigit():
            raise ValueError(f"pattern {pattern!r}: write 'custom{slot[1:]}' (one spelling in configs, logs and on "
                             "the command line; 'custom:N' was the old config spelling)")
        if slot != name and slot.isdigit():
            return custom_pattern_id(int(slot))
        if not name.isdigit():
            raise ValueError(f"unknown pattern {pattern!r}; use one of {', '.join(BUILTIN_PATTERNS)}, none, "
                             f"custom0..custom{MAX_CUSTOM_PATTERNS - 1} or a pattern id")
        pattern = int(name)
    if isinstance(pattern, bool) or not isinstance(pattern, int) or not 0 <= pattern <= 255:
        raise ValueError(f"pattern {pattern!r}: expected a pattern name or an id 0..255")
    return int(pattern)


def pattern_name(pattern: int) -> str:
    """A pattern id as people say it and :func:`pattern_id` reads it ("EI", "custom1", "none",
    "test-motor"); logs and configs use this one spelling."""
    for p in BUILTIN_PATTERNS.values():
        if p.id == pattern:
            return p.name
    if CUSTOM_PATTERN_BASE <= pattern < CUSTOM_PATTERN_BASE + MAX_CUSTOM_PATTERNS:
        return f"custom{pattern - CUSTOM_PATTERN_BASE}"
    if pattern == PatternId.NONE:
        return "none"
    if pattern == 255:
        return "test-motor"
    return f"#{pattern}"


def describe_step(step: Step) -> str:
    """One step as ``"1:low 5:low 200/600 ms"`` (finger:level, then on-time / gap)."""
    on = " ".join(f"{f.number}:{_LEVEL_NAMES.get(v, v)}" for f, v in zip(FINGERS, step.levels) if v) or "silence"
    return f"{on} {step.duration_ms}/{step.gap_ms} ms"


@dataclass(frozen=True)
class CustomPattern:
    """A pattern for one of the glove's RAM slots.

    Attributes
    ----------
    slot : int
        0 .. MAX_CUSTOM_PATTERNS-1.
    name : str
        For people; the glove only knows the slot.
    steps : tuple of Step
    """

    slot: int
    name: str
    steps: tuple[Step, ...]

    @property
    def pattern_id(self) -> int:
        """The id to play it with."""
        return custom_pattern_id(self.slot)


def _fail(where: str, message: str) -> PatternFileError:
    return PatternFileError(f"{where}: {message}")


def _int(value: Any, where: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise _fail(where, f"{value!r}: expected an integer {low}..{high}")
    return value


def _level(value: Any, where: str) -> int:
    if isinstance(value, str) and value in _LEVELS_BY_NAME:
        return _LEVELS_BY_NAME[value].value
    raise _fail(where, f"level {value!r}: use one of {', '.join(_LEVELS_BY_NAME)}")


_STEP_KEYS = {"fingers", "level", "levels", "duration_ms", "gap_ms"}


def _step(raw: Any, where: str) -> Step:
    if not isinstance(raw, Mapping):
        raise _fail(where, "a step is a table like { fingers = [3], level = \"mid\" }")
    unknown = set(raw) - _STEP_KEYS
    if unknown:
        raise _fail(where, f"unknown key {sorted(unknown)[0]!r}; a step has {', '.join(sorted(_STEP_KEYS))}")
    if ("levels" in raw) == ("fingers" in raw or "level" in raw):
        raise _fail(where, "give either fingers + level, or levels (one level per finger 1..5)")
    if "levels" in raw:
        names = raw["levels"]
        if not isinstance(names, list) or len(names) != MOTOR_COUNT:
            raise _fail(where, f"levels must list {MOTOR_COUNT} levels, finger 1 (thumb) to {MOTOR_COUNT} (little)")
        levels = tuple(_level(v, f"{where}.levels[{i}]") for i, v in enumerate(names))
        loudest = max(levels)
    else:
        if "fingers" not in raw or "level" not in raw:
            raise _fail(where, "fingers and level go together, e.g. { fingers = [1, 5], level = \"high\" }")
        fingers = raw["fingers"]
        if not isinstance(fingers, list) or not fingers:
            raise _fail(where, "fingers must be a list of finger numbers, 1 = thumb .. 5 = little")
        loudest = _level(raw["level"], f"{where}.level")
        chosen = {_int(f, f"{where}.fingers", 1, MOTOR_COUNT) for f in fingers}
        levels = tuple(loudest if number in chosen else 0 for number in range(1, MOTOR_COUNT + 1))
    default_ms = next(level.pulse_ms for level in LEVELS if level.value == loudest)
    duration_ms = _int(raw.get("duration_ms", default_ms), f"{where}.duration_ms", 0, 65535)
    gap_ms = _int(raw.get("gap_ms", GAP_MS), f"{where}.gap_ms", 0, 65535)
    return Step(levels, duration_ms, gap_ms)


def parse_custom_patterns(document: Mapping[str, Any], source: str = "patterns") -> list[CustomPattern]:
    """Read ``[[patterns]]`` tables (see the module docstring) into :class:`CustomPattern`.

    Raises
    ------
    PatternFileError
        Saying which pattern and step is wrong and how to fix it.
    """
    unknown = set(document) - {"patterns"}
    if unknown:
        raise _fail(source, f"unknown table {sorted(unknown)[0]!r}; put each pattern in a [[patterns]] table")
    tables = document.get("patterns")
    if not isinstance(tables, list) or not tables:
        raise _fail(source, "no [[patterns]] table: see `swarmtouch glove define --help` for the format")
    patterns: list[CustomPattern] = []
    for i, table in enumerate(tables):
        where = f"{source}: patterns[{i}]"
        if not isinstance(table, Mapping):
            raise _fail(where, "each pattern is a [[patterns]] table")
        extra = set(table) - {"slot", "name", "steps"}
        if extra:
            raise _fail(where, f"unknown key {sorted(extra)[0]!r}; a pattern has slot, name and steps")
        if "slot" not in table:
            raise _fail(where, f"add slot = 0..{MAX_CUSTOM_PATTERNS - 1}")
        slot = _int(table["slot"], f"{where}.slot", 0, MAX_CUSTOM_PATTERNS - 1)
        name = table.get("name", f"custom{slot}")
        if not isinstance(name, str):
            raise _fail(f"{where}.name", f"{name!r}: expected a string")
        where = f"{where} ({name})"
        steps_raw = table.get("steps")
        if not isinstance(steps_raw, list) or not 1 <= len(steps_raw) <= MAX_STEPS:
            raise _fail(where, f"steps must list 1..{MAX_STEPS} steps (the glove keeps at most {MAX_STEPS})")
        steps = tuple(_step(raw, f"{where} steps[{k}]") for k, raw in enumerate(steps_raw))
        if any(p.slot == slot for p in patterns):
            raise _fail(where, f"slot {slot} is already used by another pattern in this file")
        patterns.append(CustomPattern(slot, name, steps))
    return patterns


def load_custom_patterns(path: str | Path) -> list[CustomPattern]:
    """Read a custom pattern TOML file (see :func:`parse_custom_patterns`)."""
    path = Path(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise PatternFileError(f"cannot read {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise PatternFileError(f"{path} is not valid TOML: {exc}") from None
    return parse_custom_patterns(document, str(path))

