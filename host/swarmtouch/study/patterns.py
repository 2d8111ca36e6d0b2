"""The patterns a study presents: built-ins or custom ones, each with its response key.

::

    patterns = study_patterns(None)                                  # the paper's six, keys 1..6
    patterns = study_patterns(["CL", "CR", "EL", "ER"])              # the obstacle side patterns
    patterns = study_patterns(["CD", "EI"], keys="fj")               # a subset, on keys f and j
    patterns = study_patterns(None, load_custom_patterns("new.toml"))  # every pattern of a file
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from swarmtouch.links.glove.patterns import CustomPattern, describe_step
from swarmtouch.protocol import BUILTIN_PATTERNS, Step

DEFAULT_KEYS = "123456789"
RESERVED_KEYS = {"p": "pause", "q": "quit"}
"""Keys the trial loop keeps for itself."""


class StudyPatternError(ValueError):
    """The pattern set or its keys cannot be used; the message says how to fix it."""


@dataclass(frozen=True)
class StudyPattern:
    """One stimulus of the study and the key that answers it.

    Attributes
    ----------
    name : str
        What the CSV records and the participant sees ("EI", "EI-stronger").
    pattern_id : int
        What the glove plays (a built-in id, or ``CUSTOM_PATTERN_BASE + slot``).
    steps : tuple of Step
        The pattern's steps, as the glove plays them.
    key : str
        The single (lower-case) key that answers "this one".
    description : str
        For people: "contracted, decreasing" or "custom slot 0".
    slot : int or None
        The custom slot to define on the glove before playing it; None for a built-in.
    """

    name: str
    pattern_id: int
    steps: tuple[Step, ...]
    key: str
    description: str
    slot: int | None = None

    @property
    def duration_ms(self) -> int:
        """One play, gaps included [ms]."""
        return sum(step.duration_ms + step.gap_ms for step in self.steps)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy (steps as ``[levels, duration_ms, gap_ms]``)."""
        return {"name": self.name, "pattern_id": self.pattern_id, "key": self.key, "description": self.description,
                "slot": self.slot, "steps": [[list(s.levels), s.duration_ms, s.gap_ms] for s in self.steps]}

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any]) -> "StudyPattern":
        """The inverse of :meth:`to_dict`."""
        steps = tuple(Step(tuple(levels), duration_ms, gap_ms) for levels, duration_ms, gap_ms in raw["steps"])
        return cls(raw["name"], int(raw["pattern_id"]), steps, raw["key"], raw["description"], raw["slot"])

    def describe(self) -> str:
        """The steps in words ("1:low 5:low 200/600 ms | ...")."""
        return "  |  ".join(map(describe_step, self.steps))


def _keys(keys: str | None, count: int) -> list[str]:
    chosen = list(DEFAULT_KEYS if keys is None else keys.lower())
    if keys is None and count > len(DEFAULT_KEYS):
        raise StudyPatternError(f"{count} patterns need --keys with {count} keys (the default keys are 1..9)")
    if keys is not None and len(chosen) != count:
        raise StudyPatternError(f"--keys {keys!r} gives {len(chosen)} keys for {count} patterns: give one key per "
                                "pattern, in the order of --patterns")
    if len(set(chosen)) != len(chosen):
        raise StudyPatternError(f"--keys {keys!r} uses a key twice: each pattern needs its own key")
    for key in chosen:
        if key in RESERVED_KEYS:
            raise StudyPatternError(f"key {key!r} is kept for {RESERVED_KEYS[key]}: choose another in --keys")
        if not key.isprintable() or key.isspace():
            raise StudyPatternError(f"key {key!r} cannot be typed as one visible key: use letters or digits")
    return chosen[:count]


def resolve_keys(keys: str | None, names: Sequence[str], counterbalance: int | None = None) -> str | None:
    """``--keys`` as one key per pattern, in the order of ``names``.

    ``keys`` is one of: None (the default keys), a key per pattern in order (``"fj"``), a mapping
    ``"CD=f,EI=j"`` naming every pattern, or ``"rotate"``: the default keys shifted by the
    participant's counterbalancing number, so that across participants every pattern is
    answered with every key position equally often.

    Raises
    ------
    StudyPatternError
        For a mapping that misses or repeats a pattern, or ``rotate`` without a number.
    """
    if keys is None or ("=" not in keys and keys.strip().lower() != "rotate"):
        return keys
    if keys.strip().lower() == "rotate":
        if counterbalance is None:
            raise StudyPatternError("--keys rotate needs the participant's --counterbalance number (or a subject id "
                                    "ending in one, e.g. P3)")
        if len(names) > len(DEFAULT_KEYS):
            raise StudyPatternError(f"--keys rotate works for up to {len(DEFAULT_KEYS)} patterns: give the keys")
        base = DEFAULT_KEYS[:len(names)]
        shift = (counterbalance - 1) % len(names)
        return base[shift:] + base[:shift]
    mapping: dict[str, str] = {}
    for part in keys.split(","):
        name, _, key = part.partition("=")
        if not name.strip() or len(key.strip()) != 1:
            raise StudyPatternError(f"--keys {keys!r}: write PATTERN=KEY pairs, one key each, e.g. CD=f,EI=j")
        if name.strip().upper() in mapping:
            raise StudyPatternError(f"--keys {keys!r} maps {name.strip()} twice")
        mapping[name.strip().upper()] = key.strip()
    missing = [n for n in names if n.strip().upper() not in mapping]
    extra = sorted(set(mapping) - {n.strip().upper() for n in names})
    if missing or extra:
        raise StudyPatternError(f"--keys {keys!r}: " + "; ".join(
            ([f"no key for {', '.join(missing)}"] if missing else []) +
            ([f"{', '.join(extra)} not among the patterns"] if extra else [])))
    return "".join(mapping[n.strip().upper()] for n in names)


def study_patterns(names: Sequence[str] | None, custom: Sequence[CustomPattern] = (),
                   keys: str | None = None) -> tuple[StudyPattern, ...]:
    """The patterns to present, in the order their keys are assigned.

    Parameters
    ----------
    names : sequence of str, optional
        Built-in names ("CD"), names from the custom file ("EI-stronger") or custom slots
        ("custom0"). By default every custom pattern when ``custom`` is given, else the paper's six
        built-ins (the obstacle side patterns ``CL CR EL ER`` are chosen by name).
    custom : sequence of CustomPattern
        Patterns of a custom pattern file (they are uploaded to the glove before the study).
    keys : str, optional
        One key per pattern, in order; digits 1.. by default.

    Raises
    ------
    StudyPatternError
        For an unknown or repeated name, two patterns with one name, or unusable keys.
    """
    by_name: dict[str, tuple[int, tuple[Step, ...], str, int | None]] = {}
    for p in sorted(BUILTIN_PATTERNS.values(), key=lambda p: p.id):
        described = f"{p.state}, {p.trend}" if p.side == "none" else f"{p.state}, pushed {p.side}"
        by_name[p.name.upper()] = (p.id, p.steps, described, None)
    custom_names = []
    for c in custom:
        if c.name.upper() in by_name:
            raise StudyPatternError(f"custom pattern {c.name!r} (slot {c.slot}) has the name of a built-in pattern: "
                                    "rename it in its file, so answers cannot be mistaken for the built-in")
        entry = (c.pattern_id, c.steps, f"custom slot {c.slot}", c.slot)
        by_name[f"CUSTOM{c.slot}"] = entry
        by_name[c.name.upper()] = entry
        custom_names.append(c.name)
    if names is None:
        names = custom_names or [p.name for p in sorted(BUILTIN_PATTERNS.values(), key=lambda p: p.id)
                                 if p.side == "none"]
    if len(names) < 2:
        raise StudyPatternError(f"{len(names)} pattern(s): a recognition study needs at least two, "
                                "e.g. --patterns CD,EI")
    chosen: list[StudyPattern] = []
    keys_list = _keys(keys, len(names))
    for name, key in zip(names, keys_list):
        entry = by_name.get(name.strip().upper())
        if entry is None:
            known = ", ".join([*(p.name for p in BUILTIN_PATTERNS.values()), *custom_names])
            hint = "" if custom else " (custom patterns need --pattern-file)"
            raise StudyPatternError(f"unknown pattern {name!r}: use {known}{hint}")
        pattern_id, steps, description, slot = entry
        label = next((c.name for c in custom if c.slot == slot), name.strip().upper()) if slot is not None \
            else name.strip().upper()
        if any(p.pattern_id == pattern_id for p in chosen):
            raise StudyPatternError(f"pattern {name!r} is listed twice in --patterns")
        if any(p.name.upper() == label.upper() for p in chosen):
            raise StudyPatternError(f"two patterns are called {label!r}: rename the custom one in its file")
        chosen.append(StudyPattern(label, pattern_id, steps, key, description, slot))
    return tuple(chosen)
