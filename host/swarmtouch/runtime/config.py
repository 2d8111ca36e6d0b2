"""The runtime's configuration: one TOML file, validated whole before anything connects.

Sections (see ``swarmtouch/configs/paper_lab.toml`` for a complete example):

- ``[run]``: ``name`` (run directory suffix), ``log_dir``;
- ``[loop]``: control rate and fault timings (:class:`LoopParams`);
- ``[flight]``: takeoff, approach and landing (:class:`FlightParams`);
- ``[mocap]``: the motion-capture source (``swarmtouch.mocap``) plus ``hand_body``;
- ``[[drones]]``: ``name`` (as in the formation), ``uri``, ``body`` (mocap rigid body),
  ``enabled``, ``initial_position_m``, ``type``; or ``[drones] crazyflies_yaml = "FILE"``
  (Crazyswarm2's file, :mod:`swarmtouch.runtime.fleet`);
- ``[drone_types.NAME]``: battery thresholds, firmware parameters, arming (:class:`~swarmtouch.runtime.fleet.DroneType`);
- ``[formation]``, ``[controller]``: the impedance formation controller;
- ``[swarm_link]``: how the Crazyflie links connect and watch (``SwarmLinkConfig``);
- ``[glove]``: the glove link (``swarmtouch.links.glove.config``), ``required``, ``priority``;
  leave it out to fly without a glove.

Every error names the dotted key and says how to fix it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, Mapping

import numpy as np

from swarmtouch.controller.formation_controller import ControllerParams, load_controller_config
from swarmtouch.obstacle_field import ObstacleSpec, obstacles_from_config
from swarmtouch.controller.formation import Formation
from swarmtouch.runtime.fleet import DEFAULT_TYPE, DroneType, parse_drone_types, read_crazyflies_yaml  # noqa: F401
from swarmtouch.links.crazyflie.config import SwarmLinkConfig, resolve_hosts
from swarmtouch.mocap import SourceConfig, parse_source_config
from swarmtouch.paramsets import (ConfigError, ParamSet, check_ranges, from_mapping,
                                  parse_toml, ranged, read_text, reject_unknown_keys, require_mapping)

SECTIONS = ("run", "loop", "flight", "mocap", "drones", "drone_types", "formation", "controller", "swarm_link", "glove",
            "obstacles")


@dataclass(frozen=True)
class LoopParams(ParamSet):
    """The control loop (``[loop]``).

    Attributes
    ----------
    rate_hz : float
        Control rate [Hz] (paper 80); setpoints and extpos go out once per tick.
    guidance_s : float
        Length of the guidance phase [s]; 0 = until Ctrl-C (or the ``l`` key: :mod:`swarmtouch.runtime.keys`).
    hand_lost_hold_s : float
        Hand not tracked for longer than this [s] -> the formation holds position until it is back.
    drone_lost_s : float
        A drone not tracked for longer than this [s] is landed; the others hold.
    mocap_wait_s : float
        Preflight: how long every body may take to appear in the motion capture [s].
    status_period_s : float
        Progress line period [s]; 0 = quiet.
    sync_to_mocap : bool
        Start each tick when a new motion-capture frame arrives (the paper runs both at 80 Hz),
        so a frame waits for no timer: latency is the tick's own work. Ticks never come closer
        than 0.75 periods (faster streams are thinned) nor further than 1.5 periods (a stalled
        stream does not stall the setpoints). False: a fixed-rate timer reads the newest frame.
    """

    config_path: ClassVar[str] = "loop"
    rate_hz: float = ranged(80.0, gt=0, le=500, note="cflib streams 20-250 Hz well; the paper flies 80")
    guidance_s: float = ranged(0.0, ge=0, le=86400, note="0 = until Ctrl-C")
    hand_lost_hold_s: float = ranged(0.5, gt=0, le=60)
    drone_lost_s: float = ranged(0.5, gt=0, le=60)
    mocap_wait_s: float = ranged(5.0, gt=0, le=600)
    status_period_s: float = ranged(1.0, ge=0, le=3600, note="0 = quiet")
    sync_to_mocap: bool = True

    def __post_init__(self) -> None:
        check_ranges(self)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class FlightParams(ParamSet):
    """Takeoff, approach to the formation, and landing (``[flight]``).

    Attributes
    ----------
    takeoff_height_m : float
        Height of the high-level takeoff before the drones move to their formation places [m].
    takeoff_s : float
        Duration of the takeoff [s].
    approach_s : float
        Duration of the high-level go_to from takeoff to the formation [s].
    arrive_tolerance_m : float
        Every drone within this of its formation place -> guidance starts [m].
    arrive_timeout_s : float
        Longest wait for the formation after the approach [s]; then the run lands.
    landed_height_m : float
        A drone below this is landed [m].
    land_timeout_s : float
        Longest wait for every drone to land [s].
    max_speed_mps : float
        Fastest a goal may move [m/s]; becomes the controller's per-tick goal step.
    on_drone_land : {"hold", "continue", "land_all"}
        A drone leaves the flight during guidance on command (a critical battery) and lands.
        ``hold`` (default): the others hold their places (as after a lost drone) until the operator
        lands them (guidance cannot simply go on: the formation's children would follow a drone on
        its way to the floor); ``continue``: guidance goes on with the others; ``land_all``: every
        drone lands and the run ends. (A drone *lost* always lands and holds the others.)
    """

    config_path: ClassVar[str] = "flight"
    takeoff_height_m: float = ranged(0.5, gt=0, le=10)
    takeoff_s: float = ranged(2.0, gt=0, le=60)
    approach_s: float = ranged(2.5, gt=0, le=60)
    arrive_tolerance_m: float = ranged(0.15, gt=0, le=2)
    arrive_timeout_s: float = ranged(6.0, gt=0, le=600)
    landed_height_m: float = ranged(0.1, gt=0, le=1)
    land_timeout_s: float = ranged(8.0, gt=0, le=600)
    max_speed_mps: float = ranged(2.0, gt=0, le=10, note="a Crazyflie flies safely well below 3 m/s")
    on_drone_land: Literal["hold", "continue", "land_all"] = "hold"

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class DroneConfig:
    """One drone (``[[drones]]``).

    Attributes
    ----------
    name : str
        Its name in the formation.
    uri : str
        Its cflib link URI.
    body : str
        Its motion-capture rigid body (the name by default).
    enabled : bool
        False: listed, but not flown (as Crazyswarm2's ``enabled``).
    initial_position_m : (x, y, z) or None
        Where it stands before takeoff [m; world]: preflight refuses it more than
        ``INITIAL_POSITION_TOLERANCE_M`` from there, and ``run --sim`` starts it there.
    type : str
        Its ``[drone_types.NAME]`` (battery thresholds, firmware parameters, arming).
    """

    name: str
    uri: str
    body: str | None = None
    enabled: bool = True
    initial_position_m: tuple[float, float, float] | None = None
    type: str = "default"

    def __post_init__(self) -> None:
        if not self.name or not self.uri:
            raise ValueError("name: missing; every drone needs a name (as in the formation) and a uri")
        if self.body is None:
            object.__setattr__(self, "body", self.name)


@dataclass(frozen=True)
class GloveSettings:
    """The glove as the runtime uses it: the link config, whether flight needs it, its priority."""

    link: Any  # swarmtouch.links.glove.config.GloveLinkConfig
    required: bool = True
    priority: int = 1


@dataclass(frozen=True)
class RuntimeConfig:
    """Everything a run needs, validated."""

    name: str
    log_dir: Path
    loop: LoopParams
    flight: FlightParams
    mocap: SourceConfig
    hand_body: str
    drones: tuple[DroneConfig, ...]
    formation: Formation
    controller: ControllerParams
    swarm_link: SwarmLinkConfig
    glove: GloveSettings | None
    text: str = field(default="", repr=False)
    obstacles: tuple[ObstacleSpec, ...] = ()
    drone_types: Mapping[str, DroneType] = field(default_factory=lambda: {DEFAULT_TYPE: DroneType()})

    def drone_type(self, i: int) -> DroneType:
        """The :class:`~swarmtouch.runtime.fleet.DroneType` of drone row ``i``."""
        return self.drone_types[self.drones[i].type]

    @property
    def uris(self) -> list[str]:
        return [d.uri for d in self.drones]

    @property
    def bodies(self) -> list[str]:
        return [d.body for d in self.drones]


def _as_config_error(exc: Exception, section: str) -> ConfigError:
    message = str(exc)
    return ConfigError(message if message.startswith(section) else f"{section}: {message}")


def _drones(raw: Any, formation: Formation, types: Mapping[str, DroneType],
            rename: bool = False) -> tuple[tuple[DroneConfig, ...], Formation]:
    """The enabled drones, in the formation's row order (and the formation, renamed when asked)."""
    if not isinstance(raw, list) or not raw:
        raise ConfigError('drones: missing; add one [[drones]] table per drone with name = "cf1", uri = "radio://..." '
                          "and body = <its motion-capture rigid body>")
    drones = []
    for i, table in enumerate(raw):
        drone = from_mapping(DroneConfig, table, f"drones[{i}]")
        if drone.type not in types:
            raise ConfigError(f"drones[{i}].type: '{drone.type}' is not defined; add a [drone_types.{drone.type}] "
                              f"table or use one of: {', '.join(types)}")
        if drone.enabled:
            drones.append((i, drone))
    if not drones:
        raise ConfigError("drones: every drone has enabled = false; enable the ones that fly")
    if rename and any(d.name not in formation.index for _, d in drones):
        # Crazyswarm2's robots keep their names: they take the formation's places in file order.
        if len(drones) != formation.n_drones:
            raise ConfigError(f"drones: {len(drones)} enabled robots for formation '{formation.name}' of "
                              f"{formation.n_drones} drones; enable exactly {formation.n_drones} or choose another formation")
        formation = renamed(formation, [d.name for _, d in drones])
    for i, drone in drones:
        if drone.name not in formation.index:
            raise ConfigError(f"drones[{i}].name: '{drone.name}' is not a drone of formation '{formation.name}' "
                              f"(its drones: {', '.join(formation.drones)})")
    drones = [d for _, d in drones]
    names = [d.name for d in drones]
    missing = [n for n in formation.drones if n not in names]
    if missing:
        raise ConfigError(f"drones: formation '{formation.name}' needs {', '.join(missing)} too; add (or enable) a "
                          "[[drones]] table for each")
    for attr in ("name", "uri", "body"):
        values = [getattr(d, attr) for d in drones]
        dup = sorted({v for v in values if values.count(v) > 1})
        if dup:
            raise ConfigError(f"drones: {attr} {', '.join(dup)} is used twice; every drone needs its own")
    # Rows follow the formation's order, whatever order the file lists them in.
    return tuple(sorted(drones, key=lambda d: formation.index[d.name])), formation


def renamed(formation: Formation, names: list[str]) -> Formation:
    """``formation`` with its drones (in row order) called ``names``."""
    mapping = dict(zip(formation.drones, names))
    links = tuple(dataclasses.replace(link, child=mapping[link.child], parent=mapping.get(link.parent, link.parent))
                  for link in formation.links)
    return dataclasses.replace(formation, drones=tuple(names), links=links)


def _fleet(document: Mapping[str, Any], base_dir: Path | None, crazyflies: str | Path | None) -> tuple[Any, Any, bool]:
    """The ``drones`` list and ``drone_types`` tables, from the config or a crazyflies.yaml."""
    raw, types = document.get("drones"), document.get("drone_types")
    if crazyflies is None and isinstance(raw, Mapping):
        reject_unknown_keys(raw, ("crazyflies_yaml",), "drones")
        crazyflies = raw.get("crazyflies_yaml")
        if not isinstance(crazyflies, str) or not crazyflies:
            raise ConfigError('drones.crazyflies_yaml: must be the path of a crazyflies.yaml in quotes, '
                              'like crazyflies_yaml = "crazyflies.yaml"')
        if base_dir is not None and not Path(crazyflies).is_absolute():
            crazyflies = base_dir / crazyflies  # relative to the config file, as a lab copies both
    if crazyflies is None:
        return raw, types, False
    fleet = read_crazyflies_yaml(crazyflies)
    return fleet["drones"], {**fleet["drone_types"], **(types or {})}, True


def _glove(raw: Any) -> GloveSettings | None:
    if raw is None:
        return None
    from swarmtouch.links.glove.config import parse_glove_config

    table = dict(require_mapping(raw, "glove"))
    required = table.pop("required", True)
    priority = table.pop("priority", 1)
    if not isinstance(required, bool):
        raise ConfigError("glove.required: must be true (no takeoff without the glove) or false")
    if not isinstance(priority, int) or not 0 <= priority <= 255:
        raise ConfigError("glove.priority: must be an integer 0..255 (the priority of the runtime's patterns)")
    try:
        link = parse_glove_config(table)
    except ValueError as exc:
        raise _as_config_error(exc, "glove") from None
    return GloveSettings(link, required, priority)


def load_runtime_config(source: str | Path | Mapping[str, Any], *, text: str | None = None,
                        crazyflies: str | Path | None = None) -> RuntimeConfig:
    """Parse and validate a runtime config.

    Parameters
    ----------
    source : path or mapping
        A TOML file, or an already parsed document.
    text : str, optional
        The document's text (stored in the run directory); read from the file when a path is given.
    crazyflies : path, optional
        A Crazyswarm2 ``crazyflies.yaml`` whose enabled robots are the drones (``run --crazyflies``);
        it replaces the config's ``[[drones]]``.

    Raises
    ------
    ConfigError
        The first problem found, with its dotted key and the fix.
    """
    base_dir = None
    if isinstance(source, (str, Path)):
        text = read_text(source, "config")
        document = parse_toml(text, source)
        base_dir = Path(source).parent
    else:
        document = dict(source)
    reject_unknown_keys(document, SECTIONS, "")

    run = dict(require_mapping(document.get("run", {}), "run"))
    reject_unknown_keys(run, ("name", "log_dir"), "run")
    name = str(run.get("name", "run"))
    if not name.replace("-", "").replace("_", "").isalnum():
        raise ConfigError(f"run.name: '{name}' must be letters, digits, - and _ (it names the run directory)")

    loop = from_mapping(LoopParams, document.get("loop", {}), "loop")
    flight = from_mapping(FlightParams, document.get("flight", {}), "flight")

    if "mocap" not in document:
        raise ConfigError('mocap: missing; add a [mocap] table (type = "natnet", server_ip = ...; see README)')
    mocap_table = dict(require_mapping(document["mocap"], "mocap"))
    hand_body = mocap_table.pop("hand_body", "hand")
    try:
        mocap = parse_source_config(mocap_table)
    except ValueError as exc:
        raise _as_config_error(exc, "mocap") from None

    formation, controller = load_controller_config(document)
    # The controller's goal step limit follows the flight's top speed at this loop rate.
    max_step_m = flight.max_speed_mps / loop.rate_hz
    controller = dataclasses.replace(
        controller, tick_s=loop.period_s,
        safety=dataclasses.replace(controller.safety, max_goal_step_m=min(controller.safety.max_goal_step_m, max_step_m)),
    )
    raw_drones, raw_types, from_yaml = _fleet(document, base_dir, crazyflies)
    drone_types = parse_drone_types(raw_types)
    drones, formation = _drones(raw_drones, formation, drone_types, rename=from_yaml)
    if hand_body in {d.body for d in drones}:
        raise ConfigError(f"mocap.hand_body: '{hand_body}' is also a drone's body; the hand needs its own rigid body")

    swarm_table = dict(require_mapping(document.get("swarm_link", {}), "swarm_link"))
    # A lost drone must not land the others: the runtime lands it and holds the rest.
    swarm_table.setdefault("on_link_lost", "continue")
    try:
        swarm_link = from_mapping(SwarmLinkConfig, swarm_table, "swarm_link")
    except ValueError as exc:
        raise _as_config_error(exc, "swarm_link") from None
    # Link hosts name their drones; checked (and turned into indices) here, at load.
    swarm_link = resolve_hosts(swarm_link, [d.name for d in drones], [d.uri for d in drones])

    lo, hi = controller.safety.geofence_min_m, controller.safety.geofence_max_m
    if not lo[2] <= flight.takeoff_height_m <= hi[2]:
        raise ConfigError(f"flight.takeoff_height_m: {flight.takeoff_height_m} m is outside the geofence's height "
                          f"{lo[2]}..{hi[2]} m (controller.safety); raise it or widen the geofence")

    span = np.ptp(np.asarray(formation.nominal_m, float), axis=0)
    room = np.asarray(hi, float) - np.asarray(lo, float)
    if np.any(span > room + 1e-9):  # no translation fits it inside (runtime/approach.py moves it whole)
        axis = int(np.argmax(span - room))
        raise ConfigError(f"controller.safety.geofence_min_m: formation '{formation.name}' spans {span[axis]:.2f} m along "
                          f"{'xyz'[axis]}, more than the geofence's {room[axis]:.2f} m; widen the geofence or choose a "
                          "smaller formation")
    log_dir = run.get("log_dir", "runs")
    if not isinstance(log_dir, str) or not log_dir.strip():
        raise ConfigError(f'run.log_dir: must be a directory path in quotes, like log_dir = "runs", got {log_dir!r}')
    return RuntimeConfig(
        name=name, log_dir=Path(log_dir), loop=loop, flight=flight, mocap=mocap,
        hand_body=str(hand_body), drones=drones, formation=formation, controller=controller,
        swarm_link=swarm_link, glove=_glove(document.get("glove")), text=text or "",
        obstacles=obstacles_from_config(document.get("obstacles")),
        drone_types=drone_types,
    )
