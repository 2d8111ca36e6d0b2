"""The built-in formations' names and short specs (``rhombus``, ``line:N``, ``grid:ROWSxCOLS``):
the one parser of the short names, light enough for the CLI to import at start (no numpy or
scipy; :mod:`swarmtouch.controller.formation` builds the formations)."""

from __future__ import annotations

from typing import Any

from swarmtouch.paramsets import ConfigError

BUILTIN_ARGS: dict[str, tuple[str, ...]] = {
    "rhombus": ("side_m", "hand_distance_m"),
    "triangle": ("side_m", "hand_distance_m"),
    "line": ("n", "spacing_m"),
    "grid": ("rows", "cols", "spacing_m"),
}
"""The built-in formations by config name, with the keys each takes."""

BUILTIN_REQUIRED: dict[str, tuple[str, ...]] = {"line": ("n",), "grid": ("rows", "cols")}
"""The sizes a built-in needs, in the order its short spec gives them."""

BUILTIN_SPEC_HELP = "rhombus, triangle, line:N or grid:ROWSxCOLS"
"""The short names :func:`builtin_table` reads (``swarmtouch formation``, ``demo --formation``)."""


def builtin_table(spec: str, spacing_m: float | None = None) -> dict[str, Any]:
    """The ``[formation]`` table a short name stands for: the one parser of ``line:N`` and
    ``grid:ROWSxCOLS``.

    Parameters
    ----------
    spec : str
        ``rhombus``, ``triangle``, ``line:N`` or ``grid:ROWSxCOLS`` (e.g. ``grid:3x4``).
    spacing_m : float, optional
        Drone spacing of a line or grid [m]; None keeps the builtin's default.

    Returns
    -------
    dict
        A table for :func:`formation_from_mapping` (which checks the sizes' ranges).

    Raises
    ------
    ConfigError
        An unknown name, or a size that is missing, malformed or given to a formation without one.
    """
    name, colon, size = spec.partition(":")
    if name not in BUILTIN_ARGS:
        raise ConfigError(f"{spec}: unknown formation {name!r}; use {BUILTIN_SPEC_HELP}")
    if name not in BUILTIN_REQUIRED:
        if colon:
            raise ConfigError(f"{spec}: {name} takes no size; use plain {name!r}")
        return {"builtin": name}
    numbers = size.split("x")
    if len(numbers) != len(BUILTIN_REQUIRED[name]) or not all(v.isdigit() for v in numbers):
        raise ConfigError(f"{spec}: give the size as line:N or grid:ROWSxCOLS, e.g. grid:3x4")
    table: dict[str, Any] = {"builtin": name, **{key: int(v) for key, v in zip(BUILTIN_REQUIRED[name], numbers)}}
    if spacing_m is not None:
        table["spacing_m"] = spacing_m
    return table
