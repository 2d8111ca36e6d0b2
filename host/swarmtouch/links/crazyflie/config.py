"""Settings and errors of the Crazyflie swarm link.

The settings are a :class:`~swarmtouch.paramsets.ParamSet`: the ``[swarm_link]`` table is read
with :func:`swarmtouch.paramsets.from_mapping`, so a bad value is one :class:`ConfigError` in the
one format (``swarm_link.on_missing: must be one of 'abort', 'continue', got 'stop'``); the same
checks run when the settings are built in code.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import ClassVar, Literal

from swarmtouch.paramsets import ParamSet, check_choice, check_ranges, ranged

OnMissing = Literal["abort", "continue"]
OnLinkLost = Literal["land_all", "continue"]
ON_MISSING_CHOICES: tuple[str, ...] = typing.get_args(OnMissing)
ON_LOST_CHOICES: tuple[str, ...] = typing.get_args(OnLinkLost)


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
        0 disables it (lost links are then detected from cflib's 10 Hz pings alone).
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
        Landing durations are ``height / landing_speed`` but at least the minimum. The speed is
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
    """

    connect_timeout_s: float = ranged(10.0, gt=0, le=300)
    config_path: ClassVar[str] = "swarm_link"

    on_missing: OnMissing = "abort"
    toc_cache_dir: str | None = None
    lost_link_timeout_s: float = ranged(0.5, gt=0.15, le=10, note="it must exceed cflib's 0.1 s ping period")
    on_link_lost: OnLinkLost = "land_all"
    telemetry_period_ms: int = ranged(50, ge=0, le=2550, note="0 disables it")
    estimator_settle_timeout_s: float = ranged(10.0, gt=0, le=300)
    estimator_variance_threshold: float = ranged(0.001, gt=0, le=1)
    estimator_log_period_ms: int = ranged(100, ge=10, le=2550)
    estimator_window: int = ranged(10, ge=2, le=1000)
    use_kalman_estimator: bool = True
    param_timeout_s: float = ranged(2.0, gt=0, le=60)
    landing_speed_mps: float = ranged(0.4, gt=0, le=2)
    min_landing_duration_s: float = ranged(1.0, gt=0, le=60)
    notify_stop_remain_valid_ms: int = ranged(200, ge=0, le=5000)
    emergency_stop_repeats: int = ranged(3, ge=1, le=100)
    watchdog_period_s: float = ranged(0.05, gt=0, le=1)

    def __post_init__(self) -> None:
        # ValueError naming the field: from_mapping turns it into the ConfigError with the table's path.
        check_ranges(self)
        check_choice("on_missing", self.on_missing, ON_MISSING_CHOICES)
        check_choice("on_link_lost", self.on_link_lost, ON_LOST_CHOICES)
        if self.telemetry_period_ms % 10:
            raise ValueError(f"telemetry_period_ms: must be 0 or a multiple of 10 (cflib logs in 10 ms steps), got "
                             f"{self.telemetry_period_ms}")
        if self.estimator_log_period_ms % 10:
            raise ValueError(f"estimator_log_period_ms: must be a multiple of 10 (cflib logs in 10 ms steps), got "
                             f"{self.estimator_log_period_ms}")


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
