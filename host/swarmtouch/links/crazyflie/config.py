"""Settings and errors of the Crazyflie swarm link.

The settings are a :class:`~swarmtouch.paramsets.ParamSet`: the ``[swarm_link]`` table is read
with :func:`swarmtouch.paramsets.from_mapping`, so a bad value is one :class:`ConfigError` in the
one format (``swarm_link.on_missing: must be one of 'abort', 'continue', got 'stop'``); the same
checks run when the settings are built in code.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, replace
from typing import ClassVar, Literal, Sequence

from swarmtouch.paramsets import ConfigError, ParamSet, check_choice, check_ranges, ranged

OnMissing = Literal["abort", "continue"]
OnLinkLost = Literal["land_all", "continue"]
ON_MISSING_CHOICES: tuple[str, ...] = typing.get_args(OnMissing)
ON_LOST_CHOICES: tuple[str, ...] = typing.get_args(OnLinkLost)


@dataclass(frozen=True)
class LinkHostSpec:
    """One ``[[swarm_link.host]]`` table: a link host and the drones it owns.

    Attributes
    ----------
    name
        The host's name; a host on another machine joins with ``swarmtouch link-host --name NAME``.
    drones
        Its drones: names from ``[[drones]]``, 0-based indices, or URIs.
    remote
        True: a person starts it on another machine (``swarmtouch link-host --connect ...``);
        False: the runtime starts it on this machine.
    """

    name: str
    drones: tuple[int | str, ...]
    remote: bool = False


@dataclass(frozen=True)
class SwarmLinkConfig(ParamSet):
    """How the swarm link connects, watches and lands the drones.

    Attributes
    ----------
    connect_timeout_s
        Time every drone gets to reach cflib's ``fully_connected`` (TOCs and all parameter
        values downloaded). cflib itself never gives up, so this is the only bound.
    on_missing
        ``"abort"``: if any drone does not connect, close every link and raise.
        ``"continue"``: fly with the drones that connected (the report names the others).
    toc_cache_dir
        Directory for the drones' TOC cache (speeds up reconnects), or None. It must be yours
        and not writable by group or others; files are parsed strictly, never as cflib does
        (with ``eval``); see :mod:`swarmtouch.links.crazyflie.toc_cache`.
    lost_link_timeout_s
        A drone from which nothing (ping echo, log data) arrived for this long is lost.
    on_link_lost
        ``"land_all"``: land every other drone when one is lost; ``"continue"``: only report.
    telemetry_period_ms
        Period of the telemetry log block (estimated position, battery, supervisor state);
        0 disables it (lost links are then detected from the link's pings alone). 100 ms matches
        the runtime, which reads telemetry every 8th tick (10 Hz); 50 ms cost 9 % of a core more
        at 50 drones (each packet in wakes two cflib threads; bench/bench_swarm_link.py).
    estimator_settle_timeout_s, estimator_variance_threshold, estimator_log_period_ms,
    estimator_window
        Preflight waits until, over the last ``estimator_window`` samples of
        ``kalman.varPX/PY/PZ`` logged every ``estimator_log_period_ms``, each variance varies by
        less than the threshold (cflib's own criterion, at a faster period).
    use_kalman_estimator
        Preflight selects the Kalman estimator (``stabilizer.estimator = 2``), which external
        positions need.
    param_timeout_s
        How long a confirmed parameter write may take.
    landing_speed_mps, min_landing_duration_s
        Landing durations are ``height / landing_speed`` but at least the minimum (2.5 s, as
        Crazyswarm2's ``land(0.04, 2.5)``: the firmware stops the motors when the plan ends, and a
        drone lags a shorter plan: from 0.5 m, 1.0 s ended 21 cm up; the height is the
        firmware's setpoint's during a takeoff, see ``link_rules.landing_duration_s``). The speed is
        the landing's average: the firmware's plan (a 7th-order polynomial, at rest at both ends)
        peaks at 35/16 of it: 0.875 m/s for the default 0.4 m/s, which lies in the 0.38-0.5 m/s
        of Crazyswarm2's and cflib's examples from 1 m (``land(0.04, 2.5)``, ``1 + Z`` s;
        ``land(0.0, 2.0)``) and brings a drone from 1 m to below 5 cm in ~2.4 s
        (``bench/bench_console.py --land``); the motors stop 0.3 s after the plan ends.
    notify_stop_remain_valid_ms
        After the last streamed setpoint, how long the firmware keeps it before the high-level
        commander takes over (``send_notify_setpoint_stop``).
    emergency_stop_repeats
        Emergency stops are sent this many times (a radio may drop one).
    watchdog_period_s
        How often link health is checked.
    hosts
        0: every drone's link runs in this process. N > 0: N link-host processes on this machine,
        drones spread evenly (cflib's threads leave the runtime's GIL). Or name the hosts and
        their drones in ``host`` (``[[swarm_link.host]]``), not both.
    host
        Explicit link hosts, each with its drones; every drone in exactly one.
    listen
        Zenoh endpoint the runtime listens on for link hosts on other machines
        (``swarmtouch link-host --connect tcp/THIS-IP:7447``); hosts on this machine use a free
        loopback port instead.
    lost_runtime_timeout_s
        A link host that hears nothing from the runtime for this long lands its drones itself.
    lost_host_timeout_s
        The runtime declares a link host's drones lost when it has heard nothing from it for this long.
    host_start_timeout_s
        How long the runtime waits for every link host to join before it gives up on the missing ones.
    """

    connect_timeout_s: float = ranged(10.0, gt=0, le=300)
    config_path: ClassVar[str] = "swarm_link"

    on_missing: OnMissing = "abort"
    toc_cache_dir: str | None = None
    lost_link_timeout_s: float = ranged(0.5, gt=0.15, le=10, note="a silent drone is pinged after a third of it, and cflib's ping period was 0.1 s")
    on_link_lost: OnLinkLost = "land_all"
    telemetry_period_ms: int = ranged(100, ge=0, le=2550, note="0 disables it")
    estimator_settle_timeout_s: float = ranged(10.0, gt=0, le=300)
    estimator_variance_threshold: float = ranged(0.001, gt=0, le=1)
    estimator_log_period_ms: int = ranged(100, ge=10, le=2550)
    estimator_window: int = ranged(10, ge=2, le=1000)
    use_kalman_estimator: bool = True
    param_timeout_s: float = ranged(2.0, gt=0, le=60)
    landing_speed_mps: float = ranged(0.4, gt=0, le=2)
    min_landing_duration_s: float = ranged(2.5, gt=0, le=60)
    notify_stop_remain_valid_ms: int = ranged(200, ge=0, le=5000)
    emergency_stop_repeats: int = ranged(3, ge=1, le=100)
    watchdog_period_s: float = ranged(0.05, gt=0, le=1)
    hosts: int = ranged(0, ge=0, le=64, note="0 keeps every link in the runtime's process")
    host: tuple[LinkHostSpec, ...] = ()
    listen: str = "tcp/0.0.0.0:7447"
    lost_runtime_timeout_s: float = ranged(0.5, gt=0.1, le=10, note="above the runtime's 0.1 s heartbeat")
    lost_host_timeout_s: float = ranged(0.5, gt=0.1, le=10, note="above the link host's 0.05 s state period")
    host_start_timeout_s: float = ranged(30.0, gt=0, le=600)

    def __post_init__(self) -> None:
        # ValueError naming the field: from_mapping turns it into the ConfigError with the table's path.
        check_ranges(self)
        if self.hosts and self.host:
            raise ValueError("hosts: give either hosts = N or [[swarm_link.host]] tables, not both")
        names = [h.name for h in self.host]
        if len(set(names)) != len(names) or any(not n.strip() or "/" in n or "*" in n for n in names):
            raise ValueError(f"host: names must be distinct and free of '/' and '*', got {names}")
        check_choice("on_missing", self.on_missing, ON_MISSING_CHOICES)
        check_choice("on_link_lost", self.on_link_lost, ON_LOST_CHOICES)
        if self.telemetry_period_ms % 10:
            raise ValueError(f"telemetry_period_ms: must be 0 or a multiple of 10 (cflib logs in 10 ms steps), got "
                             f"{self.telemetry_period_ms}")
        if self.estimator_log_period_ms % 10:
            raise ValueError(f"estimator_log_period_ms: must be a multiple of 10 (cflib logs in 10 ms steps), got "
                             f"{self.estimator_log_period_ms}")

    @property
    def uses_hosts(self) -> bool:
        """The drones' links run in link-host processes (``hosts`` or ``host`` is set)."""
        return bool(self.hosts or self.host)


class SwarmLinkError(RuntimeError):
    """Something the swarm link cannot do; the message says what to do next."""


class SwarmConnectError(SwarmLinkError):
    """Some drones did not connect and ``on_missing`` is ``"abort"``; see ``report``."""

    def __init__(self, message: str, report: object) -> None:
        super().__init__(message)
        self.report = report


class PreflightError(SwarmLinkError):
    """Preflight failed on some drones; ``failures`` maps drone index to the reason."""

    def __init__(self, message: str, failures: dict[int, str]) -> None:
        super().__init__(message)
        self.failures = failures


def host_assignment(config: SwarmLinkConfig, names: Sequence[str], uris: Sequence[str]) -> list[tuple[str, bool, list[int]]]:
    """Which drones each link host owns: ``[(host name, remote, [drone indices])]``.

    ``hosts = N`` spreads the drones evenly over ``local0..local{N-1}`` (contiguous blocks);
    ``[[swarm_link.host]]`` tables name theirs by drone name, index or URI.

    Raises
    ------
    ConfigError
        A drone named twice, not at all, or unknown (the message names the key and the fix).
    """
    n = len(uris)
    if config.hosts:
        count = min(config.hosts, n)
        return [(f"local{k}", False, list(range(k * n // count, (k + 1) * n // count))) for k in range(count)]
    owner: dict[int, str] = {}
    out = []
    for h, spec in enumerate(config.host):
        key = f"swarm_link.host[{h}].drones"
        indices = []
        for ref in spec.drones:
            if isinstance(ref, int) and 0 <= ref < n:
                i = ref
            elif isinstance(ref, str) and ref in names:
                i = list(names).index(ref)
            elif isinstance(ref, str) and ref in uris:
                i = list(uris).index(ref)
            else:
                raise ConfigError(f"{key}: {ref!r} is no drone; use a name from [[drones]], an index "
                                  f"0..{n - 1} or a URI")
            if i in owner:
                raise ConfigError(f"{key}: drone {ref!r} is already on host '{owner[i]}'; give each drone one host")
            owner[i] = spec.name
            indices.append(i)
        out.append((spec.name, spec.remote, indices))
    if config.host:
        left = [names[i] if i < len(names) else str(i) for i in range(n) if i not in owner]
        if left:
            raise ConfigError(f"swarm_link.host: drones {left} are on no host; add them to a [[swarm_link.host]] "
                              "table's drones")
    return out


def resolve_hosts(config: SwarmLinkConfig, names: Sequence[str], uris: Sequence[str]) -> SwarmLinkConfig:
    """``config`` with every host's drones as indices (checked); see :func:`host_assignment`."""
    if not config.host:
        if config.hosts:
            host_assignment(config, names, uris)
        return config
    resolved = host_assignment(config, names, uris)
    return replace(config, host=tuple(LinkHostSpec(name, tuple(ix), remote) for name, remote, ix in resolved))
