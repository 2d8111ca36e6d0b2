"""Test support: motion-capture streams of a hand, a drone plant, and a closed loop around the
controller, all on a simulated clock (deterministic, no wall time)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from swarmtouch.controller.hand_velocity import HandPose
from swarmtouch_sim.data import hand_trajectory_paths

if TYPE_CHECKING:
    from swarmtouch.controller.formation_controller import ControllerTick, FormationController

TICK_S = 1.0 / 80.0


@dataclass
class MocapStream:
    """Hand frames as a motion-capture system delivers them: time stamps, positions, quaternions."""

    stamp_s: np.ndarray
    pos_m: np.ndarray
    quat_xyzw: np.ndarray | None = None
    name: str = "stream"

    def frame_at(self, time_s: float) -> HandPose | None:
        """The latest frame captured at or before ``time_s`` (repeats it until the next arrives)."""
        i = int(np.searchsorted(self.stamp_s, time_s, side="right")) - 1
        if i < 0:
            return None
        quat = None if self.quat_xyzw is None else self.quat_xyzw[i]
        return HandPose(self.pos_m[i], quat, float(self.stamp_s[i]))

    def without(self, keep: np.ndarray) -> MocapStream:
        """The stream with only the frames where ``keep`` is true."""
        quat = None if self.quat_xyzw is None else self.quat_xyzw[keep]
        return MocapStream(self.stamp_s[keep], self.pos_m[keep], quat, self.name)

    @property
    def duration_s(self) -> float:
        return float(self.stamp_s[-1])


def recorded_streams() -> list[MocapStream]:
    """The three real recorded hand trajectories (60 Hz Vicon, jittery stamps)."""
    streams = []
    for path in hand_trajectory_paths():
        data = np.loadtxt(path, delimiter=",", skiprows=1)
        streams.append(MocapStream(data[:, 0], data[:, 1:4], data[:, 4:8], path.stem))
    return streams


def jittery_stamps(duration_s: float, rate_hz: float = 60.0, jitter_s: float = 0.0008,
                   seed: int = 0) -> np.ndarray:
    """Frame times at ``rate_hz`` with uniform jitter, like the recorded Vicon data (+-1 ms)."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * rate_hz) + 1
    stamps = np.arange(n) / rate_hz + rng.uniform(-jitter_s, jitter_s, n)
    stamps[0] = 0.0
    return np.maximum.accumulate(stamps)


def sweep_stream(direction=(1.0, 0.0, 0.0), peak_speed_mps: float = 1.5, move_s: float = 1.2,
                 before_s: float = 0.5, after_s: float = 3.0, start_m=(0.0, 0.0, 1.2),
                 noise_m: float = 1e-4, seed: int = 0) -> MocapStream:
    """A hand at rest, then one sweep with a raised-cosine speed profile peaking at
    ``peak_speed_mps`` along ``direction``, then at rest again."""
    stamps = jittery_stamps(before_s + move_s + after_s, seed=seed)
    unit = np.asarray(direction, float) / np.linalg.norm(direction)
    tau = np.clip(stamps - before_s, 0.0, move_s)
    # Integral of peak * (1 - cos(2 pi t / T)) / 2.
    travel = peak_speed_mps * (tau / 2.0 - move_s * np.sin(2.0 * np.pi * tau / move_s) / (4.0 * np.pi))
    rng = np.random.default_rng(seed + 1)
    pos = np.asarray(start_m, float) + travel[:, None] * unit + rng.normal(0.0, noise_m, (len(stamps), 3))
    return MocapStream(stamps, pos, None, "sweep")


def sweep_velocity(stream_time_s, peak_speed_mps=1.5, move_s=1.2, before_s=0.5) -> np.ndarray:
    """True speed of :func:`sweep_stream` at the given times."""
    tau = np.asarray(stream_time_s) - before_s
    inside = (tau > 0) & (tau < move_s)
    return np.where(inside, peak_speed_mps * (1.0 - np.cos(2.0 * np.pi * tau / move_s)) / 2.0, 0.0)


def constant_speed_stream(speed_mps: float, direction=(1.0, 0.0, 0.0), ramp_s: float = 0.4,
                          cruise_s: float = 4.5, start_m=(0.0, 0.0, 1.2), noise_m: float = 1e-4,
                          seed: int = 0) -> MocapStream:
    """Rest, a smooth ramp up to ``speed_mps``, a long cruise, then stop."""
    duration = 0.5 + ramp_s + cruise_s + 2.0
    stamps = jittery_stamps(duration, seed=seed)
    t = stamps - 0.5
    up = np.clip(t / ramp_s, 0.0, 1.0)
    smooth = up * up * (3.0 - 2.0 * up)
    speed = speed_mps * smooth * (t < ramp_s + cruise_s)
    travel = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(stamps))])
    unit = np.asarray(direction, float) / np.linalg.norm(direction)
    rng = np.random.default_rng(seed + 1)
    pos = np.asarray(start_m, float) + travel[:, None] * unit + rng.normal(0.0, noise_m, (len(stamps), 3))
    return MocapStream(stamps, pos, None, f"cruise{speed_mps}")


@dataclass
class LoopRun:
    """What a closed-loop run produced, one entry per tick."""

    ticks: list[ControllerTick]
    positions_m: np.ndarray

    @property
    def goals_m(self) -> np.ndarray:
        return np.array([t.goals_m for t in self.ticks])

    @property
    def times_s(self) -> np.ndarray:
        return np.array([t.time_s for t in self.ticks])

    def patterns(self) -> list[int]:
        return [int(t.pattern) for t in self.ticks if t.pattern is not None]


def run_loop(controller: FormationController, stream: MocapStream, duration_s: float | None = None,
             tau_s: float = 0.1, tick_s: float = TICK_S, position_noise_m: float = 0.0,
             seed: int = 0) -> LoopRun:
    """Run the controller at ``tick_s`` against ``stream``, with drones that follow their goals
    like a first-order position loop of time constant ``tau_s`` (0: perfectly)."""
    formation = controller.formation
    first = stream.frame_at(0.0)
    pos = np.asarray(first.pos_m) + formation.nominal_m
    duration = stream.duration_s if duration_s is None else duration_s
    alpha = 1.0 if tau_s == 0 else 1.0 - math.exp(-tick_s / tau_s)
    rng = np.random.default_rng(seed)
    ticks, history = [], []
    for k in range(int(duration / tick_s) + 1):
        t = k * tick_s
        measured = pos + rng.normal(0.0, position_noise_m, pos.shape) if position_noise_m else pos
        tick = controller.step(t, stream.frame_at(t), measured)
        ticks.append(tick)
        history.append(measured)
        pos = pos + alpha * (tick.goals_m - pos)
    return LoopRun(ticks, np.array(history))
