"""Sources that play motion without a mocap system: a recording file, or a synthetic hand.

Both play in real time on their own thread, or, with ``stepped = true``, only when the caller
advances them (:meth:`PlaybackSource.advance_to`), so a lockstep runtime test decides time.

- ``replay``: a recording (the hand CSVs of ``swarmtouch_sim/data/hand``; further formats
  plug into :data:`swarmtouch.mocap.recording.RECORDING_FORMATS`) at its recorded sample times
  divided by ``speed``, or resampled at ``rate_hz``;
- ``synthetic``: a hand profile of :mod:`swarmtouch.mocap.trajectory` (sweep, figure eight,
  hold) at ``rate_hz``.
"""

from __future__ import annotations

import math
import threading
import time
from abc import abstractmethod
from dataclasses import dataclass
from pathlib import Path

from swarmtouch.mocap.config import require
from swarmtouch.mocap.frame import BodyPose, MocapFrame
from swarmtouch.mocap.recording import RECORDING_FORMATS, Recording, load_recording
from swarmtouch.mocap.source import Clock, MocapSource
from swarmtouch.mocap.trajectory import HAND_PROFILES, MAX_HAND_SPEED_MPS, RecordedTrajectory, Trajectory, hand_trajectory
from swarmtouch.paramsets import check_ranges, ranged

MAX_PLAYBACK_RATE_HZ = 1000.0


class PlaybackSource(MocapSource):
    """A source whose frames are computed, not received: frame ``i`` is due at ``play_time(i)``.

    Subclasses implement :meth:`_load` (read files; may raise) and :meth:`_frame` (frame ``i``
    and its play time, or None after the last).

    Parameters
    ----------
    stepped : bool
        Publish frames only from :meth:`advance_to`, never from a thread.
    clock : callable, optional
        Local clock: paces real-time playback and stamps arrivals.
    """

    def __init__(self, *, stepped: bool, clock: Clock = time.monotonic) -> None:
        super().__init__(clock=clock)
        self._stepped = stepped
        self._next_index = 0
        self._finished = False
        self._advance_lock = threading.Lock()

    @property
    def finished(self) -> bool:
        """True once the last frame of a finite playback was published."""
        return self._finished

    @abstractmethod
    def _load(self) -> None:
        """Prepare the playback (read the recording)."""

    @abstractmethod
    def _frame(self, index: int) -> tuple[float, MocapFrame] | None:
        """Play time [s from start] and content of frame ``index``; None past the end."""

    def _connect(self) -> None:
        self._load()

    def _disconnect(self) -> None:
        pass

    def _uses_thread(self) -> bool:
        return not self._stepped

    def advance_to(self, t_s: float) -> int:
        """Publish every frame due at or before play time ``t_s`` (stepped playback).

        Parameters
        ----------
        t_s : float
            Play time [s] since the start of playback.

        Returns
        -------
        int
            Number of frames published.
        """
        if not self._started:
            raise RuntimeError(f"{self.describe()}: start() the source before advancing it")
        published = 0
        with self._advance_lock:
            while not self._finished:
                item = self._frame(self._next_index)
                if item is None:
                    self._finished = True
                    break
                play_s, frame = item
                if play_s > t_s:
                    break
                self._next_index += 1
                self._publish(frame)
                published += 1
        return published

    def _receive(self, stop: threading.Event) -> None:
        start_s = self._clock()
        while not stop.is_set() and not self._finished:
            item = self._frame(self._next_index)
            if item is None:
                self._finished = True
                break
            play_s, _ = item
            delay = start_s + play_s - self._clock()
            if delay > 0:
                stop.wait(min(delay, 0.1))
                continue
            self.advance_to(play_s)


@dataclass(frozen=True, kw_only=True)
class PlaybackSettings:
    """How a recording plays: shared by the ``replay`` and ``rosbag`` sources (see there)."""

    speed: float = ranged(1.0, gt=0, le=100)
    loop: bool = False
    rate_hz: float | None = ranged(None, gt=0, le=MAX_PLAYBACK_RATE_HZ, note="or left out")
    offset_m: tuple[float, float, float] = ranged((0.0, 0.0, 0.0), ge=-100, le=100)
    stepped: bool = False

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class ReplayConfig(PlaybackSettings):
    """Settings of the ``replay`` source (``[mocap]`` with ``type = "replay"``).

    Attributes
    ----------
    path : str
        The recording file.
    format : str
        ``"auto"`` (detect) or a registered format (``"hand_csv"``).
    body : str
        Rigid-body name for a single-body recording (the hand CSV): the name the runtime's
        config uses for the hand.
    speed : float
        Playback speed: 0.5 half as fast, 2.0 twice (hand speeds scale alike).
    loop : bool
        Start over after the end (frame numbers keep counting up).
    rate_hz : float, optional
        Resample at this rate by interpolation; default: the recording's own sample times.
    offset_m : list of 3 float
        Added to every position [m], to move the recorded motion into this arena.
    stepped : bool
        Frames only when the runtime advances the source (lockstep tests).
    """

    path: str
    format: str = "auto"
    body: str = "hand"

    def __post_init__(self) -> None:
        check_ranges(self)
        require(Path(self.path).is_file(), f"path: no such file {self.path!r}; give the recording's path")
        require(
            self.format == "auto" or self.format in RECORDING_FORMATS,
            f"format: must be 'auto' or one of {', '.join(map(repr, RECORDING_FORMATS))}, got {self.format!r}",
        )


class ReplaySource(PlaybackSource):
    """Play a recording as if a mocap system were streaming it.

    Parameters
    ----------
    config : ReplayConfig
    clock : callable, optional
    """

    kind = "replay"
    config_class = ReplayConfig

    def __init__(self, config: ReplayConfig, *, clock: Clock = time.monotonic) -> None:
        super().__init__(stepped=config.stepped, clock=clock)
        self.config = config
        self.recording: Recording | None = None
        self._trajectories: dict[str, RecordedTrajectory] = {}

    def describe(self) -> str:
        cfg = self.config
        timing = f"resampled at {cfg.rate_hz} Hz" if cfg.rate_hz else "at recorded times"
        return f"replay {cfg.path} x{cfg.speed} {timing}{' looped' if cfg.loop else ''}"

    def _load(self) -> None:
        cfg = self.config
        self._use(load_recording(cfg.path, format=cfg.format, body=cfg.body))

    def _use(self, recording: Recording) -> None:
        """Play ``recording`` (with this config's speed and offset)."""
        cfg = self.config
        self.recording = recording
        self._trajectories = {
            name: RecordedTrajectory(self.recording, name, speed=cfg.speed, offset_m=cfg.offset_m)
            for name in self.recording.bodies
        }

    def _frame(self, index: int) -> tuple[float, MocapFrame] | None:
        rec, cfg = self.recording, self.config
        assert rec is not None
        if cfg.rate_hz is not None:
            return self._resampled(index)
        count = len(rec.times_s)
        lap, i = divmod(index, count)
        if lap > 0 and not cfg.loop:
            return None
        lap_s = (rec.duration_s + rec.duration_s / max(count - 1, 1)) / cfg.speed
        play_s = lap * lap_s + float(rec.times_s[i]) / cfg.speed
        bodies = {}
        for name, track in rec.bodies.items():
            pos = tuple(float(v) + o for v, o in zip(track.pos_m[i], cfg.offset_m))
            bodies[name] = BodyPose(pos, tuple(float(v) for v in track.quat_xyzw[i]), bool(track.valid[i]))  # type: ignore[arg-type]
        return play_s, MocapFrame(index, play_s, bodies)

    def _resampled(self, index: int) -> tuple[float, MocapFrame] | None:
        cfg = self.config
        play_s = index / cfg.rate_hz  # type: ignore[operator]
        any_trajectory = next(iter(self._trajectories.values()))
        duration = any_trajectory.duration_s
        if play_s > duration and not cfg.loop:
            return None
        t = math.fmod(play_s, duration) if cfg.loop else play_s
        bodies = {}
        for name, trajectory in self._trajectories.items():
            pose = trajectory.pose(t)
            bodies[name] = BodyPose(pose.pos_m, pose.quat_xyzw, pose.tracking_valid)
        return play_s, MocapFrame(index, play_s, bodies)


@dataclass(frozen=True)
class SyntheticConfig:
    """Settings of the ``synthetic`` source: a hand profile played in-process, no network.

    Attributes
    ----------
    hand : str
        ``sweep`` (the paper's right-to-left move), ``figure8`` or ``hold``.
    body : str
        Rigid-body name of the hand.
    peak_speed_mps : float
        Peak hand speed [m/s] (the paper's hands stay below 1.5).
    center_m : list of 3 float
        Centre of the motion [m; world].
    sweep_length_m : float
        Length of the sweep [m].
    loop : bool
        Repeat a sweep (back and forth) forever.
    rate_hz : float
        Frame rate [Hz].
    stepped : bool
        Frames only when the runtime advances the source.
    """

    hand: str = "sweep"
    body: str = "hand"
    peak_speed_mps: float = ranged(1.0, gt=0, le=MAX_HAND_SPEED_MPS)
    center_m: tuple[float, float, float] = ranged((0.0, 0.0, 1.0), ge=-100, le=100)
    sweep_length_m: float = ranged(1.0, gt=0, le=20)
    loop: bool = False
    rate_hz: float = ranged(120.0, gt=0, le=MAX_PLAYBACK_RATE_HZ)
    stepped: bool = False

    def __post_init__(self) -> None:
        check_ranges(self)
        require(self.hand in HAND_PROFILES, f"hand: must be one of {', '.join(map(repr, HAND_PROFILES))}, got {self.hand!r}")


class TrajectorySource(PlaybackSource):
    """Frames of bodies that follow trajectories, at a fixed rate: mocap without a network.

    Parameters
    ----------
    trajectories : dict of str to Trajectory
        Body name to its motion.
    rate_hz : float
        Frame rate [Hz]; frame ``i`` shows time ``i / rate_hz``.
    stepped : bool
        Frames only from :meth:`advance_to`.
    clock : callable, optional
    """

    kind = "trajectory"

    def __init__(
        self, trajectories: dict[str, Trajectory], rate_hz: float, *, stepped: bool = False, clock: Clock = time.monotonic
    ) -> None:
        super().__init__(stepped=stepped, clock=clock)
        if not trajectories:
            raise ValueError("give at least one body trajectory")
        if not rate_hz > 0:
            raise ValueError(f"rate_hz = {rate_hz}: must be > 0")
        self.trajectories = dict(trajectories)
        self.rate_hz = rate_hz
        self._duration_s = max(t.duration_s for t in self.trajectories.values())

    def describe(self) -> str:
        return f"{self.kind} {', '.join(sorted(self.trajectories))} at {self.rate_hz} Hz"

    def _load(self) -> None:
        pass

    def _frame(self, index: int) -> tuple[float, MocapFrame] | None:
        t_s = index / self.rate_hz
        if t_s > self._duration_s:
            return None
        bodies = {}
        for name, trajectory in self.trajectories.items():
            pose = trajectory.pose(t_s)
            bodies[name] = BodyPose(pose.pos_m, pose.quat_xyzw, pose.tracking_valid)
        return t_s, MocapFrame(index, t_s, bodies)


class SyntheticSource(TrajectorySource):
    """The ``synthetic`` source: a configured hand profile as a :class:`TrajectorySource`."""

    kind = "synthetic"
    config_class = SyntheticConfig

    def __init__(self, config: SyntheticConfig, *, clock: Clock = time.monotonic) -> None:
        trajectory = hand_trajectory(
            config.hand, peak_speed_mps=config.peak_speed_mps, center_m=config.center_m,
            sweep_length_m=config.sweep_length_m, loop=config.loop,
        )
        super().__init__({config.body: trajectory}, config.rate_hz, stepped=config.stepped, clock=clock)
        self.config = config
