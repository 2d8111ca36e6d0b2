"""Formations from TOML: the ``[formation]`` table (a built-in by name with its sizes, or any graph
of links with offsets), read through the one config engine (:mod:`swarmtouch.paramsets`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from swarmtouch.controller.builtin_spec import BUILTIN_ARGS, BUILTIN_REQUIRED
from swarmtouch.controller.formation import HAND, Formation, Link, grid, line, rhombus, triangle
from swarmtouch.controller.impedance import ImpedanceParams
from swarmtouch.paramsets import (
    ConfigError,
    Range,
    check_vector,
    key_path,
    read_toml,
    reject_unknown_keys,
    require_mapping,
)


BUILTINS = {"rhombus": rhombus, "triangle": triangle, "line": line, "grid": grid}
"""Built-in formations by config name."""

BUILTIN_LENGTH_RANGE = Range(gt=0, le=20, note="metres")
BUILTIN_COUNT_RANGE = Range(ge=1, le=256, note="drones; a Crazyradio serves a few dozen")
_BUILTIN_RANGES = {**dict.fromkeys(("side_m", "hand_distance_m", "spacing_m"), BUILTIN_LENGTH_RANGE),
                   **dict.fromkeys(("n", "rows", "cols"), BUILTIN_COUNT_RANGE)}
OFFSET_RANGE = Range(ge=-100, le=100, note="metres from parent to child")


def formation_from_mapping(mapping: Mapping[str, Any], path: str = "formation") -> Formation:
    """Build a formation from its config table (see the module docs for the format).

    Parameters
    ----------
    mapping : Mapping
        The ``[formation]`` table, e.g. ``tomllib.load(f)["formation"]``.
    path : str
        Dotted location of the table, used in error messages.

    Raises
    ------
    ConfigError
        Unknown keys, bad values, unknown parents, missing offsets, cycles...; the message names
        the key and the fix.
    """
    mapping = require_mapping(mapping, path)
    impedance = ImpedanceParams.from_mapping(mapping.get("impedance", {}), key_path(path, "impedance"))
    if "builtin" in mapping:
        return _builtin_from_mapping(mapping, impedance, path)
    reject_unknown_keys(mapping, ("name", "drones", "links", "impedance"), path)
    for key in ("drones", "links"):
        if key not in mapping:
            raise ConfigError(f"{key_path(path, key)}: missing; give the drones and their links, "
                              f"or a builtin = \"{' | '.join(BUILTINS)}\"")
    drones = mapping["drones"]
    if not isinstance(drones, list) or not all(isinstance(d, str) for d in drones):
        raise ConfigError(f"{key_path(path, 'drones')}: must be a list of drone names, got {drones!r}")
    links_table = mapping["links"]
    if not isinstance(links_table, list):
        raise ConfigError(f"{key_path(path, 'links')}: must be an array of tables ([[formation.links]])")
    links = [_link_from_mapping(entry, impedance, drones, f"{key_path(path, 'links')}[{i}]")
             for i, entry in enumerate(links_table)]
    name = mapping.get("name", "custom")
    if not isinstance(name, str):
        raise ConfigError(f"{key_path(path, 'name')}: must be a string, got {name!r}")
    try:
        return Formation(name, tuple(drones), tuple(links))
    except ValueError as exc:
        raise ConfigError(f"{path}: {str(exc).removeprefix('formation: ')}") from None


def _link_from_mapping(entry: Any, defaults: ImpedanceParams, drones: list[str], where: str) -> Link:
    entry = require_mapping(entry, where)
    reject_unknown_keys(entry, ("child", "parent", "offset_m", "impedance"), where)
    for key in ("child", "parent", "offset_m"):
        if key not in entry:
            fix = "[dx, dy, dz] in metres from parent to child" if key == "offset_m" else "a drone name"
            if key == "parent":
                fix = f"{HAND!r} or a drone name"
            raise ConfigError(f"{key_path(where, key)}: missing; give {fix}")
    child, parent = entry["child"], entry["parent"]
    if child not in drones:
        raise ConfigError(f"{key_path(where, 'child')}: unknown drone {child!r}; add it to drones or use one "
                          f"of: {', '.join(drones)}")
    if parent != HAND and parent not in drones:
        raise ConfigError(f"{key_path(where, 'parent')}: unknown parent {parent!r}; use {HAND!r} or one of: "
                          f"{', '.join(drones)}")
    try:
        offset = check_vector("offset_m", entry["offset_m"])
    except ValueError as exc:
        raise ConfigError(f"{where}.{exc}") from None
    for i, value in enumerate(offset):
        if not OFFSET_RANGE.contains(value):
            raise ConfigError(OFFSET_RANGE.message(f"{key_path(where, 'offset_m')}[{i}]", value))
    impedance = defaults
    if "impedance" in entry:
        impedance = defaults.replace(entry["impedance"], key_path(where, "impedance"))
    return Link(child, parent, offset, impedance)


def _builtin_from_mapping(mapping: Mapping[str, Any], impedance: ImpedanceParams, path: str) -> Formation:
    builtin = mapping["builtin"]
    if builtin not in BUILTINS:
        raise ConfigError(f"{key_path(path, 'builtin')}: unknown formation {builtin!r}; use one of "
                          f"{', '.join(BUILTINS)}, or give drones and links")
    args = BUILTIN_ARGS[builtin]
    reject_unknown_keys(mapping, ("builtin", "impedance", *args), path)
    for key in BUILTIN_REQUIRED.get(builtin, ()):
        if key not in mapping:
            raise ConfigError(f"{key_path(path, key)}: missing; the {builtin} formation needs {key}")
    kwargs = {key: mapping[key] for key in args if key in mapping}
    for key, value in kwargs.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key_path(path, key)}: must be a number, got {value!r}")
        if not _BUILTIN_RANGES[key].contains(value):
            raise ConfigError(_BUILTIN_RANGES[key].message(key_path(path, key), value))
    try:
        return BUILTINS[builtin](impedance=impedance, **kwargs)
    except ValueError as exc:
        raise ConfigError(f"{path}.{exc}") from None


def load_formation(source: str | Path, table: str = "formation") -> Formation:
    """Read a formation from a TOML file's ``[formation]`` table (or another ``table``).

    Raises
    ------
    ConfigError
        If the file is not valid TOML, has no such table, or the formation is invalid.
    """
    document = read_toml(source)
    if table not in document:
        raise ConfigError(f"{source}: no [{table}] table; add one (see swarmtouch.controller.formation_config for the format)")
    return formation_from_mapping(document[table], table)
