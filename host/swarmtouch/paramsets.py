"""Frozen parameter dataclasses built from config mappings (TOML tables), with clear errors.

Every parameter set of the controller is a frozen dataclass with the paper's defaults. Its
``from_mapping`` constructor (see :func:`from_mapping`) takes the table of a TOML file (a plain
``dict``), rejects unknown keys and bad values, and names the key and the fix in the message, so a
broken config is refused before takeoff. Field checks live in each dataclass's ``__post_init__``,
so building a parameter set in code is validated the same way.

Value ranges are declared once, on the field: ``rate_hz: float = ranged(80.0, gt=0, le=500)``
(see :func:`ranged` and :class:`Range`). :func:`from_mapping` checks every declared range, and
refuses NaN and infinity in every ``float`` field (also inside tuples), with one message format:
``loop.rate_hz: must be > 0 and <= 500, got 1000.0``. A parameter set's ``__post_init__`` calls
:func:`check_ranges` so that code-built sets obey the same ranges.

The supported field types are ``float``, ``int``, ``bool``, ``str``, ``Literal[...]``, fixed- and
variable-length tuples, ``Mapping[str, X]`` tables, ``X | None`` and nested dataclasses. This is
the one config-table engine of SwarmTouch: the controller, the runtime and the motion-capture
sources all build their settings with :func:`from_mapping`.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import difflib
import math
import os
import tempfile
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar

T = TypeVar("T")

RANGE_KEY = "swarmtouch.range"
"""Key of a field's :class:`Range` (or tuple of per-item ranges) in ``dataclasses.field`` metadata."""


@dataclass(frozen=True)
class Range:
    """The allowed values of a number field (or of each item of a tuple field).

    Attributes
    ----------
    gt, ge, lt, le : float, optional
        Exclusive / inclusive lower and upper bounds (None: unbounded on that side).
    note : str
        What the value means or how to choose it, appended to the error (``"0 = until Ctrl-C"``).
    """

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    note: str = ""

    def text(self) -> str:
        """The range as a user reads it: ``"> 0 and <= 500"``."""
        parts = [f"{op} {_number(v)}" for op, v in ((">", self.gt), (">=", self.ge), ("<", self.lt), ("<=", self.le))
                 if v is not None]
        return " and ".join(parts)

    def interval(self) -> str:
        """The range in interval notation: ``"(0, 500]"``, ``"[0, inf)"``."""
        low = f"({_number(self.gt)}" if self.gt is not None else f"[{_number(self.ge)}" if self.ge is not None else "(-inf"
        high = f"{_number(self.lt)})" if self.lt is not None else f"{_number(self.le)}]" if self.le is not None else "inf)"
        return f"{low}, {high}"

    def contains(self, value: float) -> bool:
        """True if ``value`` is finite and inside every bound."""
        return (math.isfinite(value) and (self.gt is None or value > self.gt) and (self.ge is None or value >= self.ge)
                and (self.lt is None or value < self.lt) and (self.le is None or value <= self.le))

    def message(self, key: str, value: Any) -> str:
        """The one out-of-range message: key, the allowed range, the value given, the note."""
        finite = "" if math.isfinite(value) else "a finite number "
        what = f"{finite}{self.text()}".strip() or "a finite number"
        return f"{key}: must be {what}, got {value!r}" + (f" ({self.note})" if self.note else "")


def _number(value: float) -> str:
    return repr(int(value)) if float(value).is_integer() and abs(value) < 1e15 else repr(value)


def ranged(default: Any = dataclasses.MISSING, *, gt: float | None = None, ge: float | None = None,
           lt: float | None = None, le: float | None = None, note: str = "",
           items: tuple[Range | None, ...] | None = None, **field_options: Any) -> Any:
    """A dataclass field with a declared value range (checked by :func:`from_mapping` and
    :func:`check_ranges`).

    Parameters
    ----------
    default : optional
        The field's default.
    gt, ge, lt, le : float, optional
        Bounds: greater than, at least, less than, at most. For a tuple field they apply to
        every item.
    note : str
        Appended to the error message (what the value means, what the paper uses).
    items : tuple of Range or None, optional
        For a fixed-length tuple: one range per item instead (None: only finite).
    field_options
        Passed to :func:`dataclasses.field` (``default_factory``, ``repr``...).
    """
    rule: Range | tuple[Range | None, ...] = items if items is not None else Range(gt, ge, lt, le, note)
    metadata = {**field_options.pop("metadata", {}), RANGE_KEY: rule}
    if default is not dataclasses.MISSING:
        field_options["default"] = default
    return dataclasses.field(metadata=metadata, **field_options)


def _range_errors(name: str, value: Any, rule: Range | tuple[Range | None, ...]) -> str | None:
    """The message for the first item of ``value`` outside ``rule``, or None."""
    if value is None or isinstance(value, bool):
        return None
    if isinstance(value, (tuple, list)):
        rules = rule if isinstance(rule, tuple) else (rule,) * len(value)
        for i, (item, item_rule) in enumerate(zip(value, rules)):
            problem = _range_errors(f"{name}[{i}]", item, item_rule or Range())
            if problem:
                return problem
        return None
    if not isinstance(value, (int, float)) or isinstance(rule, tuple):
        return None
    return None if rule.contains(value) else rule.message(name, value)


def field_range(cls: type, name: str) -> Any:
    """The :class:`Range` declared on field ``name`` of dataclass ``cls`` (to check a command-line
    option against the same rule as its config key)."""
    return next(f for f in dataclasses.fields(cls) if f.name == name).metadata[RANGE_KEY]


def range_summary(cls: type) -> str:
    """Every declared range of dataclass ``cls`` in one line, for the README:
    ``"`rate_hz` (0, 500], `guidance_s` [0, 86400]"`` (a per-item range lists x, y, z)."""
    parts = []
    for f in dataclasses.fields(cls):
        rule = f.metadata.get(RANGE_KEY)
        if isinstance(rule, tuple):
            labels = "xyz" if len(rule) == 3 else [str(i) for i in range(len(rule))]
            parts.append(f"`{f.name}` " + " ".join(f"{label} {(r or Range()).interval()}" for label, r in zip(labels, rule)))
        elif rule is not None:
            parts.append(f"`{f.name}` {rule.interval()}")
    return ", ".join(parts)


def check_ranges(obj: Any, error: type[Exception] = ValueError) -> None:
    """Raise ``error`` naming the first field of the dataclass ``obj`` outside its declared range.

    Call it first in ``__post_init__``; :func:`from_mapping` prefixes the config path.
    """
    for f in dataclasses.fields(obj):
        rule = f.metadata.get(RANGE_KEY)
        if rule is not None:
            problem = _range_errors(f.name, getattr(obj, f.name), rule)
            if problem:
                raise error(problem)


class ParamSet:
    """Base of the frozen parameter dataclasses: adds :meth:`from_mapping`.

    ``config_path`` is where the set usually sits in a config, used in error messages.
    """

    config_path: ClassVar[str] = ""

    @classmethod
    def from_mapping(cls, mapping: Any, path: str | None = None):
        """Build from a config table (see :func:`swarmtouch.paramsets.from_mapping`)."""
        return from_mapping(cls, mapping, cls.config_path if path is None else path)


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of range.

    The message starts with the dotted key (``controller.safety.min_separation_m: ...``) and says
    how to fix it.
    """


def key_path(path: str, key: str) -> str:
    """Join a dotted config path and a key (``"a.b" + "c" -> "a.b.c"``)."""
    return f"{path}.{key}" if path else key


def check_finite(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` naming ``name`` if it is not finite."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    return value


def check_positive(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` unless it is finite and > 0."""
    value = check_finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {value!r}")
    return value


def check_non_negative(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` unless it is finite and >= 0."""
    value = check_finite(name, value)
    if value < 0.0:
        raise ValueError(f"{name}: must be >= 0, got {value!r}")
    return value


def check_choice(name: str, value: str, choices: tuple[str, ...]) -> str:
    """Return ``value``, or raise ``ValueError`` listing ``choices`` if it is not one of them."""
    if value not in choices:
        raise ValueError(f"{name}: must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_vector(name: str, value: Any, length: int = 3) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``length`` finite floats, or raise ``ValueError``."""
    try:
        items = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a list of {length} numbers, got {value!r}") from None
    if len(items) != length:
        raise ValueError(f"{name}: must have {length} numbers, got {len(items)}: {value!r}")
    if not all(math.isfinite(v) for v in items):
        raise ValueError(f"{name}: must be finite numbers, got {value!r}")
    return items


def reject_unknown_keys(mapping: Mapping[str, Any], allowed: typing.Iterable[str], path: str) -> None:
    """Raise :class:`ConfigError` for the first key of ``mapping`` not in ``allowed``."""
    allowed = list(allowed)
    for key in mapping:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ConfigError(
                f"{key_path(path, str(key))}: unknown key; {hint}known keys: {', '.join(allowed)}"
            )


def require_mapping(value: Any, path: str) -> Mapping[str, Any]:
    """Return ``value`` if it is a mapping (a TOML table), else raise :class:`ConfigError`."""
    if not isinstance(value, Mapping):
        raise ConfigError(f"{path or 'config'}: must be a table of keys, got {type(value).__name__}")
    return value


def _convert(value: Any, hint: Any, path: str) -> Any:
    """Convert a TOML value to the field type ``hint``; raise ConfigError naming ``path``."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None:
            return None
        errors = []
        for option in args:
            try:
                return _convert(value, option, path)
            except ConfigError as exc:
                errors.append(exc)
        raise errors[0]
    if origin is Literal:
        choices = typing.get_args(hint)
        if value not in choices:
            raise ConfigError(f"{path}: must be one of {', '.join(map(repr, choices))}, got {value!r}")
        return value
    if origin in (dict, Mapping, collections.abc.Mapping):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: must be a table, got {value!r}")
        key_hint, value_hint = typing.get_args(hint)
        return {_convert(k, key_hint, f"{path}.{k}"): _convert(v, value_hint, f"{path}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(hint):
        return from_mapping(hint, value, path)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{path}: must have {len(args)} items, got {len(value)}: {value!r}")
        return tuple(_convert(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: must be true or false, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{path}: must be a finite number, got {value!r} (nan and inf are never allowed)")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: must be a whole number, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: must be a string, got {value!r}")
        return value
    return value


def from_mapping(cls: type[T], mapping: Any, path: str = "", *, ignore: typing.Iterable[str] = (),
                 given: Mapping[str, Any] | None = None) -> T:
    """Build the frozen parameter dataclass ``cls`` from a config mapping.

    Keys missing from ``mapping`` keep their defaults (a field without a default is required);
    unknown keys, values of the wrong type and values that fail the dataclass's own checks raise
    :class:`ConfigError`, whose message starts with the dotted key (``path`` + key).

    Parameters
    ----------
    cls : type
        A frozen dataclass.
    mapping : Mapping
        The config table, e.g. ``tomllib.load(f)["controller"]``.
    path : str
        Dotted location of ``mapping`` in the config, used in error messages.
    ignore : iterable of str
        Keys the caller consumes itself (such as a source's ``type``), not fields of ``cls``.
    given : Mapping, optional
        Fields the caller built itself from other keys (the glove's transport from its flat
        table); they are not keys of ``mapping``.

    Returns
    -------
    cls
        The validated parameter set.
    """
    mapping = require_mapping(mapping, path)
    ignore = tuple(ignore)
    given = dict(given or {})
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init and f.name not in given}
    reject_unknown_keys(mapping, [*fields, *ignore], path)
    for name, f in fields.items():
        if name not in mapping and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{key_path(path, name)}: missing; add `{name} = ...` to [{path or 'config'}]")
    hints = typing.get_type_hints(cls)
    kwargs = {name: _convert(value, hints[name], key_path(path, name))
              for name, value in mapping.items() if name not in ignore}
    for name, value in kwargs.items():
        rule = fields[name].metadata.get(RANGE_KEY)
        problem = None if rule is None else _range_errors(key_path(path, name), value, rule)
        if problem:
            raise ConfigError(problem)
    try:
        return cls(**kwargs, **given)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        # Field checks name the field first ("limit_m: must be > 0"); prefix the config path.
        raise ConfigError(f"{key_path(path, '')}{exc}" if path else str(exc)) from None


def read_text(source: str | Path, what: str = "file") -> str:
    """The text of a UTF-8 file (a UTF-8 byte-order mark is accepted and dropped).

    Raises
    ------
    ConfigError
        If it cannot be read or is not UTF-8 (random bytes, Latin-1...), naming the file and
        the byte offset.
    """
    try:
        data = Path(source).read_bytes()
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read the {what} ({exc.strerror}); check the path") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{source}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                          f"save the {what} as UTF-8") from None


def check_output_dir(path: str | Path, key: str) -> Path:
    """Refuse an output directory that cannot be created or written to, before anything is written.

    The check creates and removes an empty directory in ``path`` (or in its nearest existing
    parent), so it leaves nothing behind and catches what permission bits cannot tell (a
    read-only mount, ``/proc``).

    Raises
    ------
    ConfigError
        Naming ``key`` (``run.log_dir``, ``--out``) and the directory to fix.
    """
    path = Path(path)
    existing = path
    while not existing.exists() and existing.parent != existing:
        existing = existing.parent
    if not existing.is_dir():
        raise ConfigError(f"{key}: {path} cannot be a directory ({existing} is a file); choose another directory")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".swarmtouch-write-check-", dir=existing))
    except OSError as exc:
        raise ConfigError(f"{key}: cannot write to {path} ({exc.strerror or exc}); "
                          "choose a writable directory") from None
    return path


def parse_toml(text: str, source: str | Path) -> dict[str, Any]:
    """Parse TOML text; raise :class:`ConfigError` naming ``source`` and the syntax error."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc}); fix the syntax") from None


def read_toml(source: str | Path) -> dict[str, Any]:
    """Parse a TOML file; raise :class:`ConfigError` saying what to fix if it cannot be read."""
    return parse_toml(read_text(source, "config"), source)
