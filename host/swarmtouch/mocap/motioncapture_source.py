"""Vicon, Qualisys, OptiTrack, VRPN (and a mock) through IMRCLab's libmotioncapture.

libmotioncapture is an optional extra (``pip install 'swarmtouch[motioncapture]'``): its binary
wheels exist for x86-64 Linux and Windows only. Without it, this source raises
:class:`~swarmtouch.mocap.source.MocapUnavailableError` naming the extra; configuration is still
validated.

The library runs in a child process (``multiprocessing``, spawned: so a script using this source
keeps its code under ``if __name__ == "__main__":``). Its ``connect`` holds Python's global lock while it waits
for the mocap system, and waits forever when nothing answers: in our process that would freeze
every thread, Ctrl-C included, before a single drone was told to land. In a child it is
bounded by ``connect_timeout_s`` and ended with the process. Frames come back over a pipe.

The library's Python binding gives names, positions and orientations only: no frame number,
timestamp or tracking flag. Frames are numbered in arrival order and stamped with the child's
``time.monotonic()`` (the same clock as ours on Linux); a body is untracked in a frame when the
library leaves it out or reports non-finite values.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import multiprocessing
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

from swarmtouch.mocap.config import require
from swarmtouch.mocap.frame import BodyPose, MocapFrame, pose_is_finite
from swarmtouch.mocap.source import Clock, MocapConnectError, MocapSource, MocapUnavailableError
from swarmtouch.paramsets import check_ranges, ranged

log = logging.getLogger(__name__)

EXTRA_HINT = (
    "the 'motioncapture' source needs IMRCLab's libmotioncapture: install it with "
    "pip install 'swarmtouch[motioncapture]' (wheels exist for x86-64 Linux and Windows; elsewhere "
    "use the 'natnet' source for OptiTrack or build libmotioncapture from source)"
)
BACKENDS = ("vicon", "qualisys", "optitrack", "vrpn", "nokov", "fzmotion", "motionanalysis", "mock")
POLL_S = 0.1


def motioncapture_available() -> bool:
    """True when the libmotioncapture wheel is installed."""
    return importlib.util.find_spec("motioncapture") is not None


@dataclass(frozen=True)
class MotionCaptureConfig:
    """Settings of the ``motioncapture`` source (``[mocap]`` with ``type = "motioncapture"``).

    Attributes
    ----------
    backend : str
        libmotioncapture system type: vicon, qualisys, optitrack, vrpn, nokov, fzmotion,
        motionanalysis or mock.
    hostname : str
        Address of the mocap system.
    options : table of str
        Further backend settings passed as they are (``interface_ip``, ``port_command`` for
        optitrack; ``rigid_bodies = "hand(0,0,1,1,0,0,0)"`` for mock).
    connect_timeout_s : float
        How long the system may take to answer.
    """

    backend: str
    hostname: str = "localhost"
    options: Mapping[str, str] = field(default_factory=dict)
    connect_timeout_s: float = ranged(5.0, gt=0, le=600)

    def __post_init__(self) -> None:
        check_ranges(self)
        require(self.backend in BACKENDS, f"backend: must be one of {', '.join(map(repr, BACKENDS))}, got {self.backend!r}")
        require(self.connect_timeout_s > 0, f"connect_timeout_s: must be > 0, got {self.connect_timeout_s!r}")
        require("hostname" not in self.options, "options.hostname: set hostname directly, not in options")


def _worker(backend: str, settings: dict[str, str], conn: Any) -> None:
    """Child process: connect, then send ``("frame", stamp_s, bodies)`` for every frame."""
    try:
        import motioncapture

        mocap = motioncapture.connect(backend, settings)
    except BaseException as exc:  # report everything: the parent decides what to tell the user
        conn.send(("error", f"{type(exc).__name__}: {exc}", None))
        return
    conn.send(("connected", None, None))
    while True:
        mocap.waitForNextFrame()
        stamp_s = time.monotonic()
        bodies = []
        for name, body in mocap.rigidBodies.items():
            p, q = body.position, body.rotation
            bodies.append((name, (float(p[0]), float(p[1]), float(p[2])), (q.x, q.y, q.z, q.w)))
        try:
            conn.send(("frame", stamp_s, bodies))
        except (BrokenPipeError, EOFError, OSError):
            return


class MotionCaptureSource(MocapSource):
    """Rigid bodies from any system libmotioncapture supports.

    Parameters
    ----------
    config : MotionCaptureConfig
    clock : callable, optional
        Local clock for arrival stamps.
    """

    kind = "motioncapture"
    config_class = MotionCaptureConfig

    def __init__(self, config: MotionCaptureConfig, *, clock: Clock = time.monotonic) -> None:
        super().__init__(clock=clock)
        self.config = config
        self._process: multiprocessing.process.BaseProcess | None = None
        self._conn: Any = None
        self._frame_number = 0

    def describe(self) -> str:
        return f"motioncapture {self.config.backend} {self.config.hostname}"

    def _connect(self) -> None:
        if not motioncapture_available():
            raise MocapUnavailableError(EXTRA_HINT)
        cfg = self.config
        settings = {"hostname": cfg.hostname, **cfg.options}
        context = multiprocessing.get_context("spawn")
        parent_end, child_end = context.Pipe(duplex=False)
        process = context.Process(
            target=_worker, args=(cfg.backend, settings, child_end), name=f"mocap-{cfg.backend}", daemon=True
        )
        process.start()
        child_end.close()
        self._process, self._conn = process, parent_end
        # Spawning a Python child and importing the library takes a moment of its own.
        if not parent_end.poll(cfg.connect_timeout_s + 5.0):
            self._disconnect()
            raise MocapConnectError(
                f"libmotioncapture {cfg.backend} at {cfg.hostname} did not answer within {cfg.connect_timeout_s} s; "
                f"check that the mocap system runs and streams, and the hostname and options"
            )
        try:
            kind, message, _ = parent_end.recv()
        except EOFError:
            process.join(1.0)
            kind, message = "error", (
                f"the libmotioncapture process ended before connecting (exit code {process.exitcode}); "
                f"its error is printed above. From a script, keep the script's code under "
                f"`if __name__ == \"__main__\":`, which Python needs to start helper processes"
            )
        if kind == "error":
            self._disconnect()
            raise MocapConnectError(f"libmotioncapture {cfg.backend} at {cfg.hostname}: {message}")

    def _receive(self, stop: threading.Event) -> None:
        conn = self._conn
        while not stop.is_set():
            try:
                if not conn.poll(POLL_S):
                    continue
                kind, stamp_s, raw_bodies = conn.recv()
            except (EOFError, OSError):
                if stop.is_set():
                    return
                raise MocapConnectError(f"the libmotioncapture process ended (exit code {self._process.exitcode})")
            if kind != "frame":
                continue
            self._frame_number += 1
            bodies = {}
            for name, pos, quat in raw_bodies:
                bodies[name] = BodyPose(pos, quat, pose_is_finite(pos, quat) and not math.isclose(sum(q * q for q in quat), 0.0))
            self._publish(MocapFrame(self._frame_number, stamp_s, bodies))

    def _disconnect(self) -> None:
        if self._process is not None and self._process.is_alive():
            self._process.terminate()
            self._process.join(2.0)
            if self._process.is_alive():
                self._process.kill()
        if self._conn is not None:
            self._conn.close()
