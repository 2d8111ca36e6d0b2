"""The lab's drones, one by one: per-drone fields, drone types, and Crazyswarm2's ``crazyflies.yaml``.

A runtime config describes its swarm in ``[[drones]]`` tables (``name``, ``uri``, ``body``,
``enabled``, ``initial_position_m``, ``type``) and ``[drone_types.NAME]`` tables (battery
thresholds, firmware parameters, whether the firmware needs an arming request). A lab that
already has Crazyswarm2's ``crazyflies.yaml`` points ``[drones] crazyflies_yaml = "FILE"`` (or
``swarmtouch run --crazyflies FILE``) at it instead: :func:`read_crazyflies_yaml` turns it into
the same two tables, so one config engine (:func:`swarmtouch.paramsets.from_mapping`) checks both.

Crazyswarm2's format (``crazyflie/config/crazyflies.yaml``)::

    robots:                # in file order; the enabled ones fly, named as given
      cf1: {enabled: true, uri: radio://0/80/2M/E7E7E7E701, initial_position: [0, 0, 0], type: cf21}
    robot_types:
      cf21:
        motion_capture: {enabled: true, marker: default, dynamics: default}
        battery: {voltage_warning: 3.8, voltage_critical: 3.7}
        firmware_params: {stabilizer: {controller: 1}}
    all:
      firmware_params: {commander: {enHighLevel: 1}}   # every type's defaults
      firmware_logging: ...                            # Crazyswarm2's own; not used here
      broadcasts: ...

Keys Crazyswarm2 knows and SwarmTouch has no use for (``firmware_logging``, ``broadcasts``,
``motion_capture``'s marker and dynamics, ``big_quad``, ``role``, ``relative``) are accepted and
left alone; anything else is refused naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Mapping

from swarmtouch.paramsets import ConfigError, ParamSet, check_ranges, ranged, read_text, require_mapping

#: The type of a drone that names none (Crazyswarm2's and this project's defaults).
DEFAULT_TYPE = "default"

#: Crazyswarm2 keys accepted and not used, per level of the file.
_CS2_IGNORED = {"robot": ("role", "firmware_logging"), "type": ("motion_capture", "big_quad", "firmware_logging"),
                "all": ("firmware_logging", "broadcasts"), "top": ("relative", "fileversion")}


@dataclass(frozen=True)
class DroneType(ParamSet):
    """One kind of drone (``[drone_types.NAME]``, Crazyswarm2's ``robot_types``).

    Attributes
    ----------
    battery_warning_v : float
        Preflight refuses a drone below this (``pm.vbat`` on the ground); in flight it is said
        once [V] (Crazyswarm2's ``voltage_warning``).
    battery_critical_v : float
        In flight, a drone whose voltage stays below this for ``battery_hold_s`` lands [V]
        (Crazyswarm2's ``voltage_critical``).
    battery_hold_s : float
        How long the voltage must stay below a threshold in flight before it counts [s]: under
        load ``pm.vbat`` sags for a moment with every burst of thrust.
    battery_flight_sag_v : float
        In flight both thresholds are lowered by this [V]: they are resting voltages (Crazyswarm's
        battery check is made on the ground), and the motors' current pulls ``pm.vbat`` down (the
        simulated 250 mAh cell: 0.31 V at hover, 0.15 ohm at 2.1 A).
    arming_required : bool
        The firmware needs an arming request before its motors run (built with
        ``CONFIG_MOTORS_REQUIRE_ARMING``, as the Crazyflie 2.1 Brushless is): preflight sends
        ``supervisor.send_arming_request(True)`` and checks the supervisor's "is armed" bit.
    firmware_params : dict
        ``{group: {name: value}}`` written at connect and read back (Crazyswarm2's
        ``firmware_params``).
    """

    config_path: ClassVar[str] = "drone_types"
    battery_warning_v: float = ranged(3.8, gt=0, le=5, note="one LiPo cell: 3.0-4.2 V")
    battery_critical_v: float = ranged(3.7, gt=0, le=5, note="one LiPo cell: 3.0-4.2 V")
    battery_hold_s: float = ranged(1.0, ge=0, le=60)
    battery_flight_sag_v: float = ranged(0.35, ge=0, le=1)
    arming_required: bool = False
    firmware_params: dict[str, dict[str, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.battery_critical_v > self.battery_warning_v:
            raise ValueError(f"battery_critical_v: {self.battery_critical_v} V is above battery_warning_v "
                             f"{self.battery_warning_v} V; the critical voltage must be the lower one")

    @property
    def params(self) -> tuple[tuple[str, float], ...]:
        """The firmware parameters as ``("group.name", value)`` pairs, in file order."""
        return tuple((f"{group}.{name}", float(value)) for group, names in self.firmware_params.items()
                     for name, value in names.items())


def parse_drone_types(raw: Any) -> dict[str, DroneType]:
    """``[drone_types.NAME]`` tables -> ``{name: DroneType}`` (``default`` is always there)."""
    from swarmtouch.paramsets import from_mapping

    types = {DEFAULT_TYPE: DroneType()}
    for name, table in require_mapping(raw if raw is not None else {}, "drone_types").items():
        types[str(name)] = from_mapping(DroneType, table, f"drone_types.{name}")
    return types


def _number(value: Any, where: str) -> float:
    """A YAML number; PyYAML (YAML 1.1) reads ``1e-3`` (no dot) as a string, so convert those."""
    if isinstance(value, bool):
        return float(value)  # a firmware flag written as true/false
    if isinstance(value, (int, float)):
        return float(value)
    try:
        return float(str(value))
    except ValueError:
        raise ConfigError(f"{where}: must be a number, got {value!r}") from None


def _params(raw: Any, where: str) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for group, names in require_mapping(raw or {}, where).items():
        for name, value in require_mapping(names, f"{where}.{group}").items():
            out.setdefault(str(group), {})[str(name)] = _number(value, f"{where}.{group}.{name}")
    return out


def _merge(*layers: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for layer in layers:
        for group, names in layer.items():
            out.setdefault(group, {}).update(names)
    return out


def _known(table: Mapping, allowed: tuple[str, ...], level: str, where: str) -> None:
    for key in table:
        if key not in allowed and key not in _CS2_IGNORED[level]:
            raise ConfigError(f"{where}.{key}: unknown key in crazyflies.yaml; known keys: "
                              f"{', '.join(allowed + _CS2_IGNORED[level])}")


def read_crazyflies_yaml(path: str | Path) -> dict[str, Any]:
    """Crazyswarm2's ``crazyflies.yaml`` as this config's ``drones`` and ``drone_types`` tables.

    Enabled robots become ``[[drones]]`` in file order, each named as given, flying the rigid
    body of its name (Crazyswarm2's convention); ``all.firmware_params`` are every type's
    defaults, a type's own and then a robot's own ``firmware_params`` override them (a robot
    with its own parameters gets a type of its own, ``TYPE+NAME``).

    Returns
    -------
    dict
        ``{"drones": [...], "drone_types": {...}}``, for :func:`swarmtouch.runtime.config.load_runtime_config`.

    Raises
    ------
    ConfigError
        Naming the file and the key to fix.
    """
    import yaml  # PyYAML: reads Crazyswarm2's files as they are

    where = str(path)
    try:
        document = yaml.safe_load(read_text(path, "crazyflies.yaml"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{where}: not valid YAML ({line}{problem}); fix the syntax") from None
    document = require_mapping(document, where)
    _known(document, ("robots", "robot_types", "all"), "top", where)
    all_table = require_mapping(document.get("all") or {}, f"{where}: all")
    _known(all_table, ("firmware_params",), "all", f"{where}: all")
    base = _params(all_table.get("firmware_params"), f"{where}: all.firmware_params")
    types: dict[str, dict[str, Any]] = {}
    type_params: dict[str, dict] = {}
    for name, table in require_mapping(document.get("robot_types") or {}, f"{where}: robot_types").items():
        at = f"{where}: robot_types.{name}"
        table = require_mapping(table or {}, at)
        _known(table, ("battery", "firmware_params", "arming_required"), "type", at)
        out: dict[str, Any] = {}
        battery = require_mapping(table.get("battery") or {}, f"{at}.battery")
        for key in battery:
            if key not in ("voltage_warning", "voltage_critical"):
                raise ConfigError(f"{at}.battery.{key}: unknown key; known keys: voltage_warning, voltage_critical")
        if "voltage_warning" in battery:
            out["battery_warning_v"] = _number(battery["voltage_warning"], f"{at}.battery.voltage_warning")
        if "voltage_critical" in battery:
            out["battery_critical_v"] = _number(battery["voltage_critical"], f"{at}.battery.voltage_critical")
        if "arming_required" in table:  # ours: Crazyswarm2 has no key for it
            out["arming_required"] = table["arming_required"]
        type_params[str(name)] = _params(table.get("firmware_params"), f"{at}.firmware_params")
        types[str(name)] = out
    robots = require_mapping(document.get("robots") or {}, f"{where}: robots")
    drones = []
    for name, table in robots.items():
        at = f"{where}: robots.{name}"
        table = require_mapping(table or {}, at)
        _known(table, ("enabled", "uri", "initial_position", "type", "firmware_params"), "robot", at)
        enabled = table.get("enabled", True)
        if not isinstance(enabled, bool):
            raise ConfigError(f"{at}.enabled: must be true or false, got {enabled!r}")
        if not enabled:
            continue
        kind = str(table.get("type", DEFAULT_TYPE))
        if kind != DEFAULT_TYPE and kind not in types:
            raise ConfigError(f"{at}.type: '{kind}' is not in robot_types (known: {', '.join(types) or 'none'}); "
                              "add it there or fix the name")
        own = _params(table.get("firmware_params"), f"{at}.firmware_params")
        if own:
            types[f"{kind}+{name}"] = dict(types.get(kind, {}))
            type_params[f"{kind}+{name}"] = _merge(type_params.get(kind, {}), own)
            kind = f"{kind}+{name}"
        drone: dict[str, Any] = {"name": str(name), "uri": table.get("uri"), "body": str(name), "type": kind}
        if "initial_position" in table:
            drone["initial_position_m"] = table["initial_position"]
        drones.append(drone)
    if not drones:
        raise ConfigError(f"{where}: robots: no robot is enabled; set enabled: true for the drones that fly")
    used = {d["type"] for d in drones}
    drone_types = {name: {**values, "firmware_params": _merge(base, type_params.get(name, {}))}
                   for name, values in types.items() if name in used}
    if DEFAULT_TYPE in used and base:
        drone_types[DEFAULT_TYPE] = {"firmware_params": base}
    return {"drones": drones, "drone_types": drone_types}
