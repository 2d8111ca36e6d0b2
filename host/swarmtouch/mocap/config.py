"""Build a source's frozen config dataclass from a plain mapping (a TOML table), strictly.

Every problem is reported before anything connects, as a :class:`MocapConfigError` that names
the offending key (``mocap.command_port``) and says how to fix it. Unknown keys are errors, not
silently ignored, because a typo in a safety-relevant setting must not fall back to a default.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import difflib
import types
import typing
from typing import Any, Literal, Mapping, TypeVar

T = TypeVar("T")


class MocapError(RuntimeError):
    """Base class of every motion-capture error this package raises."""


class MocapConfigError(MocapError, ValueError):
    """A mocap configuration value is missing, unknown or invalid; the message says the fix."""


def _type_name(annotation: Any) -> str:
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return " or ".join(repr(a) for a in typing.get_args(annotation))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(annotation))
    if origin is tuple:
        args = typing.get_args(annotation)
        plural = {float: "numbers", int: "integers", str: "strings", bool: "booleans"}.get(args[0], _type_name(args[0]))
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {plural}"
        return f"a list of {len(args)} {plural}"
    if origin in (dict, collections.abc.Mapping):
        return "a table"
    if annotation is type(None):
        return "nothing"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(
        annotation, getattr(annotation, "__name__", str(annotation))
    )


def _coerce(value: Any, annotation: Any, key: str) -> Any:
    """Check ``value`` against ``annotation``; return it in the dataclass's form (lists to tuples)."""
    origin = typing.get_origin(annotation)
    bad = MocapConfigError(f"{key} = {value!r}: expected {_type_name(annotation)}")
    if origin is Literal:
        if value in typing.get_args(annotation):
            return value
        raise bad
    if origin in (typing.Union, types.UnionType):
        for option in typing.get_args(annotation):
            if option is type(None) and value is None:
                return None
            if option is type(None):
                continue
            try:
                return _coerce(value, option, key)
            except MocapConfigError:
                continue
        raise bad
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise bad
        args = typing.get_args(annotation)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise bad
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin in (dict, collections.abc.Mapping):
        if not isinstance(value, Mapping):
            raise bad
        key_type, value_type = typing.get_args(annotation)
        return {
            _coerce(k, key_type, f"{key}.{k}"): _coerce(v, value_type, f"{key}.{k}") for k, v in value.items()
        }
    if annotation is bool:
        if isinstance(value, bool):
            return value
        raise bad
    if annotation is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise bad
    if annotation is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise bad
    if annotation is str:
        if isinstance(value, str):
            return value
        raise bad
    raise TypeError(f"config field {key} has an annotation this parser does not know: {annotation!r}")


def from_mapping(cls: type[T], mapping: Mapping[str, Any], *, section: str, ignore: tuple[str, ...] = ()) -> T:
    """Build the frozen dataclass ``cls`` from ``mapping``, rejecting anything doubtful.

    Parameters
    ----------
    cls : type
        A dataclass whose fields have simple annotations (bool, int, float, str, Literal,
        fixed or variable tuples, str-keyed tables, unions with None). Field defaults are the
        defaults; fields without one are required. ``__post_init__`` may raise ``ValueError``
        whose message starts with the field name, to check ranges.
    mapping : Mapping
        The table from the config file.
    section : str
        Where the table sits in the file (``"mocap"``), used to name keys in errors.
    ignore : tuple of str
        Keys consumed by the caller (such as ``type``), not fields of ``cls``.

    Returns
    -------
    cls instance

    Raises
    ------
    MocapConfigError
        Naming the key and the fix: unknown key (with the closest valid one), missing required
        key, wrong type, or a value out of range.
    """
    if not isinstance(mapping, Mapping):
        raise MocapConfigError(f"[{section}] must be a table of settings, got {mapping!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    for key in mapping:
        if key in fields or key in ignore:
            continue
        close = difflib.get_close_matches(str(key), list(fields), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise MocapConfigError(
            f"{section}.{key}: unknown setting; {hint}valid settings here are: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, field in fields.items():
        key = f"{section}.{name}"
        if name not in mapping:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                raise MocapConfigError(f"{key} is required: add `{name} = ...` to [{section}]")
            continue
        kwargs[name] = _coerce(mapping[name], hints[name], key)
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise MocapConfigError(f"{section}.{exc}") from None


def require(condition: bool, message: str) -> None:
    """Raise ``ValueError(message)`` unless ``condition``; for ``__post_init__`` range checks.

    ``message`` starts with the field name (``"rate_hz = 0: must be > 0"``) so that
    :func:`from_mapping` can prefix the section.
    """
    if not condition:
        raise ValueError(message)
