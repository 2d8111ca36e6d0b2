"""What the runtime's phase machine takes each tick and what it gives back: plain data only.

Inputs (:class:`TickInputs`): the run clock, the newest motion-capture frame, what the links
reported since the last tick (:class:`LinkLost`, :class:`GloveNote`, :class:`DroneTelemetry`), the preflight's state and the
commands received (:data:`Command`: :class:`LandAll`, :class:`EmergencyStop`,
:class:`HoldGuidance`, :class:`ResumeGuidance`, :class:`LandDrone`, each naming its origin).

Outputs (:class:`TickOutput`): the orders for the links in the order they are to be carried out
(:data:`Order`), the setpoints and extpos of the tick, the tick's log row, the log's events, the
progress lines, the phases entered, and whether the tick ended the loop.

Wiring a command source (terminal keys, a battery watch, a panel): from any thread call
``Runtime.command(HoldGuidance("keys"))``, ``Runtime.command(ResumeGuidance("keys"))``,
``Runtime.command(LandDrone(i, "battery 3.05 V", origin="battery"))``; ``Runtime.request_stop(origin)``
and ``Runtime.emergency_stop(origin)`` stay for land all and the cut. The runtime queues them and
hands them to the machine at the next tick (the cut happens at once, in the caller's thread).

The shell (:mod:`swarmtouch.runtime.runner`) only translates: links and queues to inputs, outputs
to link calls and log writes. A failed landing order is handed back with
:meth:`PhaseMachine.landing_failed <swarmtouch.runtime.core.machine.PhaseMachine.landing_failed>`,
a landing's duration with :meth:`~swarmtouch.runtime.core.machine.PhaseMachine.landing_started`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np

from swarmtouch.mocap.frame import MocapFrame
from swarmtouch.runtime.record import TickState


class Phase(str, enum.Enum):
    """Where a run is."""

    PREFLIGHT = "preflight"
    TAKEOFF = "takeoff"
    GUIDANCE = "guidance"
    HOLD = "hold"
    LANDING = "landing"
    DONE = "done"


# ---------------------------------------------------------------------- commands (inputs)

@dataclass(frozen=True)
class LandAll:
    """Land every drone and end the run (Ctrl-C once, SIGTERM, the console's or Foxglove's Land all).

    ``origin`` (``terminal``, ``console``, ``foxglove``, ``api``...) and ``signal`` (the signal's
    name, or ``request_stop`` for a call) go into the ``stop_requested`` event. The first one wins.
    """

    origin: str = "terminal"
    signal: str = "request_stop"


@dataclass(frozen=True)
class EmergencyStop:
    """The motors were cut (a second Ctrl-C, the console, Foxglove): the loop ends, the run records it.

    The shell cuts the motors the moment it is asked (any thread); this command records it.
    """

    origin: str = "terminal"


@dataclass(frozen=True)
class HoldGuidance:
    """Guidance pauses: the drones keep their last goals, the glove and the log go on.

    Only in ``guidance``; anywhere else it is logged and ignored. The plan's ``loop.guidance_s``
    keeps counting.
    """

    origin: str = "terminal"


@dataclass(frozen=True)
class ResumeGuidance:
    """Guidance goes on after a :class:`HoldGuidance` (not after a fault's hold: a drone lost
    holds the others until the plan's end)."""

    origin: str = "terminal"


@dataclass(frozen=True)
class LandDrone:
    """Land one drone (``index`` in the config's drone order) for ``reason``, e.g. a critical battery.

    The others hold, go on or land by ``flight.on_drone_land`` (``hold``: they keep their places
    until the plan's end, not resumable by the operator; ``continue``: guidance goes on with the
    rest; ``land_all``: every drone lands and the run ends). During takeoff every drone lands;
    before takeoff the run is refused. A drone taken out of the flight makes the run a fault (exit 3).
    """

    index: int
    reason: str
    origin: str = "battery"


Command = Union[LandAll, EmergencyStop, HoldGuidance, ResumeGuidance, LandDrone]


# ---------------------------------------------------------------------- link notes (inputs)

@dataclass(frozen=True)
class LinkLost:
    """A drone's link died (its firmware stops it; no command reaches it)."""

    index: int | None
    reason: str


@dataclass(frozen=True)
class GloveNote:
    """Something the glove link reported.

    ``kind``: ``event`` (``fields``: ``kind``, ``pattern``, ``uptime_ms`` of the glove's event),
    ``lost`` (``reason``), ``restored``, ``restarted``, ``supply_low`` (``supply_mv``).
    """

    kind: str
    fields: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DroneTelemetry:
    """One drone's newest telemetry: ``pm.vbat`` [V] (NaN: none yet), ``pm.state`` and the
    ``supervisor.info`` bits (None: not read yet)."""

    index: int
    vbat_v: float
    pm_state: int | None = None
    supervisor_bits: int | None = None


@dataclass(frozen=True)
class MocapInput:
    """The newest motion-capture frame and its arrival on the run clock [s] (it may repeat)."""

    frame: MocapFrame
    arrival_s: float


@dataclass(frozen=True)
class TickInputs:
    """Everything one tick knows.

    Attributes
    ----------
    now_s : float
        The run clock [s] (seconds since the run's start).
    mocap : MocapInput or None
        The newest frame (None before the first).
    link_lost : tuple of LinkLost
        Drone links that died since the last tick.
    glove : tuple of GloveNote
        What the glove link reported since the last tick.
    commands : tuple of Command
        Commands received since the last tick, oldest first.
    preflight_done : bool
        The links' preflight (started by :class:`StartPreflight`) has finished.
    preflight_error : str or None
        Why it failed, if it did.
    telemetry : tuple of DroneTelemetry, or None
        The drones' batteries and supervisor bits, when read this tick (the shell reads them every
        ``TELEMETRY_EVERY_TICKS`` ticks and on the tick the preflight ends; ``()``: the link has
        telemetry but nothing came in yet). None: not read this tick.
    """

    now_s: float
    mocap: MocapInput | None = None
    link_lost: tuple[LinkLost, ...] = ()
    glove: tuple[GloveNote, ...] = ()
    commands: tuple[Command, ...] = ()
    preflight_done: bool = False
    preflight_error: str | None = None
    telemetry: tuple[DroneTelemetry, ...] | None = None


# ---------------------------------------------------------------------- orders (outputs)

@dataclass(frozen=True)
class StartPreflight:
    """Run the links' preflight (estimators settled); report it in ``TickInputs.preflight_*``."""


@dataclass(frozen=True)
class TakeOff:
    height_m: float
    duration_s: float


@dataclass(frozen=True)
class GoTo:
    """High-level go_to of every drone to ``goals_m`` (rows in config order)."""

    goals_m: np.ndarray
    duration_s: float


@dataclass(frozen=True)
class Land:
    """Land ``indices`` (None: every drone); report the duration back with ``landing_started``.

    ``wait``: block until they are down (the last resort after an error).
    """

    indices: tuple[int, ...] | None
    reason: str = "run ended"
    wait: bool = False


@dataclass(frozen=True)
class CutMotors:
    """Emergency stop: every drone's motors off now."""


@dataclass(frozen=True)
class PlayPattern:
    pattern: int
    priority: int


@dataclass(frozen=True)
class StopGlove:
    """The glove stops whatever it plays."""


Order = Union[StartPreflight, TakeOff, GoTo, Land, CutMotors, PlayPattern, StopGlove]


@dataclass
class TickOutput:
    """What to do after one tick (or one call of the machine), in order.

    Attributes
    ----------
    events : list of (kind, fields)
        Lines for ``events.jsonl``, oldest first.
    say : list of str
        Progress lines for the console.
    entered : list of Phase
        Phases entered (the shell calls its ``on_phase`` for each).
    orders : list of Order
        Link orders, to be carried out in this order.
    setpoints : (rows, goals_m) or None
        Position setpoints for those drones this tick.
    extpos : (rows, pos_m) or None
        Motion-capture positions for those drones' estimators (sent after the setpoints).
    row : swarmtouch.runtime.record.TickState or None
        The tick's log row without the loop's timing (the shell fills that in); None when the tick ended the run before its row (an abort, an
        emergency stop): then nothing more is sent.
    frame_arrival_s : float or None
        The frame this tick used, if it is new (for the loop's timing).
    """

    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    say: list[str] = field(default_factory=list)
    entered: list[Phase] = field(default_factory=list)
    orders: list[Order] = field(default_factory=list)
    setpoints: tuple[list[int], np.ndarray] | None = None
    extpos: tuple[list[int], np.ndarray] | None = None
    row: TickState | None = None
    frame_arrival_s: float | None = None

    def event(self, kind: str, **fields: Any) -> None:
        self.events.append((kind, fields))
