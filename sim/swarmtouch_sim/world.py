"""The simulated world of the demo: a Crazyflie swarm behind UDP, a fake Motive server streaming
the hand and the drones' true poses, and (optionally) the glove behind an XBee emulator.

The world runs in its own process (``python -m swarmtouch_sim.world``) so the runtime under test
shares nothing with it but sockets and ptys, exactly as with real hardware. It prints one JSON
line saying how to reach everything, then takes commands on stdin, one per line:

- ``hand``: start the hand's motion (until then it holds its start pose);
- ``lose-hand SECONDS``: the hand is untracked for that long (fault tests);
- ``kill-drone I``: drone I stops answering its link (fault tests);
- ``kill-glove``: the XBee emulator stops delivering (fault tests);
- ``pause-mocap SECONDS``: the fake Motive server sends no frames for that long (fault tests);
- ``kill-mocap``: the fake Motive server stops for good (fault tests);
- ``lose-body NAME``: the motion capture stops tracking rigid body NAME (fault tests);
- ``glove-supply MV``: the glove's supply voltage, as its firmware measures it (fault tests);
- ``restart-glove``: the glove power-cycles (a brown-out): its core starts again and sends Boot;
- ``glove-noise N``: N bytes of radio noise, foreign-schema frames among them, reach the glove;
- ``glove-status-delay SECONDS``: every XBee Transmit Status comes that much later (a slow route);
- ``battery I CHARGE``: drone I's battery state of charge becomes CHARGE (0..1; battery tests);
- ``quit``: write ``truth.csv`` (and ``glove_motors.jsonl``) into ``--out`` and exit.

With ``--layout FILE.json`` (``swarmtouch run --sim``: :mod:`swarmtouch_sim.rehearsal`) the
world is a lab's: ``{"drones": [{"body", "start_m" (or null), "arming_required", "charge"}],
"hand_body", "hand_start_m", "nominal_m"}`` -- drones named by their rigid bodies, standing where
the lab's config says (or under the hand's start in formation), the hand streamed under its
body name.

With ``--obstacles FILE.csv`` (``name,x_m,y_m[,z_m,radius_m,height_m]``, e.g. a shared flight's
``obstacles.csv``) the fake Motive also streams every obstacle as a rigid body of its name, and
``truth.csv`` flags, per drone and sample, a *collision*: the drone's true position inside an
obstacle's cylinder (``<drone>_collision``, the obstacle's index + 1, 0 for none). Every
``truth.csv`` also flags drones closer to another than the simulator's collision distance
(``<drone>_drone_collision``) and has each battery's terminal voltage (``<drone>_vbat_v``). Its last
column, ``monotonic_s``, is CLOCK_MONOTONIC when the sample was made: the simulator's own clock
starts before the run's and slips behind under load, so a run's times (its ``start`` event's
``monotonic_s`` + ``t_s``) line up with the world's through this column, not through ``t_s``.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmtouch.controller.builtin_spec import builtin_table
from swarmtouch.controller.formation_config import formation_from_mapping
from swarmtouch.mocap.trajectory import Looped, Pose, SweepTrajectory, hand_trajectory
from swarmtouch.obstacle_field import ObstacleField, read_obstacles_csv
from swarmtouch_sim.mocap.scene import MocapScene, SceneConfig
from swarmtouch_sim.mocap.server import FakeMotiveConfig, FakeMotiveServer
from swarmtouch_sim.swarm.config import SwarmConfig
from swarmtouch_sim.swarm.simulator import SimulatedSwarm

#: How long the world goes on [s] when its stdin closes without ``quit`` (the runtime died, e.g.
#: SIGKILL): long enough for truth.csv to show what the drones do on their own (the Crazyflie
#: firmware levels after 0.5 s without setpoints and stops the motors after 2 s).
ORPHAN_LINGER_S = 3.0

#: Where the demo's hand starts [m; world]: drones trail behind it along -x.
HAND_START_M = (1.0, 0.6, 1.0)


def formation_table(spec: str) -> dict:
    """A ``[formation]`` table from a short name: ``rhombus``, ``triangle``, ``line:N`` or
    ``grid:RxC`` (lines and grids 0.3 m apart, so large swarms fit a lab)."""
    return builtin_table(spec, spacing_m=0.3)


def _obstacle_marker_z(spec) -> float:
    """Where a tracked obstacle's markers sit: halfway up (1 m for one that reaches the ceiling)."""
    return 1.0 if spec.height_m is None else spec.height_m / 2.0


def demo_sweep(peak_speed_mps: float = 1.5, start_m: tuple[float, float, float] = HAND_START_M) -> Looped:
    """The demo's hand, over and over: the paper's right-to-left sweep at ``peak_speed_mps`` and
    back slower (the formation stretches: extended patterns), then a push into the formation
    and a pull back out (it compresses: contracted patterns); it starts at ``start_m``."""
    x, y, z = start_m
    start_m = tuple(start_m)
    left = (x, y - 2 * HAND_START_M[1], z)  # 1.2 m to the right
    pushed = (x - 0.6, y, z)
    out = SweepTrajectory(start_m, left, peak_speed_mps=peak_speed_mps, hold_start_s=1.0, hold_end_s=3.0)
    back = SweepTrajectory(left, start_m, peak_speed_mps=0.6 * peak_speed_mps, hold_start_s=0.0, hold_end_s=3.0)
    push = SweepTrajectory(start_m, pushed, peak_speed_mps=0.8 * peak_speed_mps, hold_start_s=0.0, hold_end_s=3.0)
    pull = SweepTrajectory(pushed, start_m, peak_speed_mps=0.5 * peak_speed_mps, hold_start_s=0.0, hold_end_s=3.0)
    return Looped(_Sequence((out, back, push, pull)))


@dataclass(frozen=True)
class _Sequence:
    """Trajectories one after the other."""

    parts: tuple

    @property
    def duration_s(self) -> float:
        return sum(p.duration_s for p in self.parts)

    def pose(self, t_s: float) -> Pose:
        for part in self.parts[:-1]:
            if t_s < part.duration_s:
                return part.pose(t_s)
            t_s -= part.duration_s
        return self.parts[-1].pose(t_s)


class TriggeredTrajectory:
    """Holds the trajectory's first pose until :meth:`trigger`, then plays it from there.

    The scene calls :meth:`pose` with its own clock; the trigger takes effect at the next call.
    """

    def __init__(self, inner) -> None:
        self.inner = inner
        self._start_s: float | None = None
        self._armed = False
        self._lost_until_s = -math.inf
        self._lose_s = 0.0
        self._last_t_s = 0.0

    @property
    def duration_s(self) -> float:
        return math.inf

    def trigger(self) -> None:
        self._armed = True

    def lose(self, seconds: float) -> None:
        """Untrack the hand for ``seconds`` from the next frame on."""
        self._lose_s = seconds

    def pose(self, t_s: float) -> Pose:
        self._last_t_s = t_s
        if self._armed and self._start_s is None:
            self._start_s = t_s
        if self._lose_s:
            self._lost_until_s, self._lose_s = t_s + self._lose_s, 0.0
        pose = self.inner.pose(0.0 if self._start_s is None else t_s - self._start_s)
        if t_s < self._lost_until_s:
            return Pose(pose.pos_m, pose.quat_xyzw, tracking_valid=False)
        return pose


class PausableMotiveServer(FakeMotiveServer):
    """The fake Motive server, with a pause (frames are built on time but not sent) for faults."""

    paused_until_s = -math.inf  # time.monotonic() until which no frame goes out

    def pause(self, seconds: float) -> None:
        self.paused_until_s = time.monotonic() + seconds

    def _send_frame(self, packet: bytes) -> None:
        if time.monotonic() >= self.paused_until_s:
            super()._send_frame(packet)


class SimGlove:
    """The glove emulator (the firmware's core, natively) at the real baud rate, behind an XBee
    pair (``"xbee"``: the host's module in API mode 2) or a bare pty (``"serial"``)."""

    def __init__(self, kind: str) -> None:
        from swarmtouch import protocol
        from swarmtouch_sim.glove import GloveEmulator
        from swarmtouch_sim.glove.xbee_emulator import XBeeModuleEmulator

        self.emulator = GloveEmulator(clock="real", baud=protocol.UART_BAUD).start()
        self.xbee = None
        if kind == "xbee":
            self.xbee = XBeeModuleEmulator(self.emulator.port, api_mode=2).start()
            self.settings = {"transport": "xbee", "port": self.xbee.port, "baud": protocol.UART_BAUD,
                             "remote": f"{self.xbee.glove_address:016X}", "api_mode": 2}
        else:
            self.settings = {"transport": "serial", "port": self.emulator.port, "baud": protocol.UART_BAUD}
        self.settings["supply_warning_mv"] = 4500  # the emulator reports 5000 mV until told otherwise

    def kill(self) -> None:
        """The radio goes out of range: nothing reaches the glove any more."""
        self._radio("kill-glove").set_link_down(True)

    def noise(self, n_bytes: int) -> None:
        """``n_bytes`` of radio noise with foreign-schema frames in it, delivered to the glove."""
        from swarmtouch_sim.glove.line_noise import line_noise

        self._radio("glove-noise").inject_to_glove(line_noise(n_bytes, seed=n_bytes))

    def _radio(self, command: str):
        if self.xbee is None:
            raise ValueError(f"{command} needs the XBee glove (--glove xbee)")
        return self.xbee

    def close(self, out: Path | None) -> None:
        if out is not None:
            with open(out / "glove_motors.jsonl", "w") as f:
                for e in self.emulator.motor_events():
                    f.write(json.dumps({"t_ms": e.t_ms, "mono_s": e.mono_s, "motor": e.motor, "duty": e.duty}) + "\n")
        if self.xbee is not None:
            self.xbee.close()
        self.emulator.close()


class SimWorld:
    """The swarm simulator, the fake Motive server and the glove emulators, wired together.

    Parameters
    ----------
    formation : str
        Built-in formation the drones start under (their ground positions).
    hand : str
        ``"sweep"`` (the demo's sweep), another profile of :func:`hand_trajectory`, or a CSV path.
    peak_speed_mps : float
        Peak hand speed of synthetic profiles.
    mocap_rate_hz : float
        Fake Motive frame rate.
    natnet_version : tuple
        NatNet version streamed.
    glove : str or None
        ``"xbee"`` (glove emulator behind the XBee emulator), ``"serial"`` or None.
    noise_m : float
        Motion-capture position noise (standard deviation) [m].
    obstacles : str or Path, optional
        An obstacle CSV: streamed as rigid bodies, and drones inside a cylinder flagged as collisions.
    layout : dict, optional
        A lab's drones and hand (see the module's ``--layout``) instead of ``formation``'s.
    """

    def __init__(self, *, formation: str = "rhombus", hand: str = "sweep", peak_speed_mps: float = 1.5,
                 mocap_rate_hz: float = 80.0, natnet_version: tuple[int, int] = (4, 1), glove: str | None = "xbee",
                 noise_m: float = 0.0, obstacles: str | Path | None = None, layout: dict | None = None) -> None:
        self.formation = formation_from_mapping(formation_table(formation), "formation")
        layout = layout or {}
        hand_start = tuple(layout.get("hand_start_m", HAND_START_M))
        inner = demo_sweep(peak_speed_mps, hand_start) if hand == "sweep" else hand_trajectory(
            hand, peak_speed_mps=peak_speed_mps, center_m=hand_start, loop=True)
        self.hand = TriggeredTrajectory(inner)
        self.formation_spec = formation
        nominal = np.asarray(layout.get("nominal_m", self.formation.nominal_m), float)
        start = np.asarray(self.hand.pose(0.0).pos_m) + nominal
        start[:, 2] = 0.0
        drones = layout.get("drones", ())
        self.names = tuple(d["body"] for d in drones) or self.formation.drones
        for k, drone in enumerate(drones):
            if drone.get("start_m") is not None:
                start[k] = drone["start_m"]
        self.swarm = SimulatedSwarm(SwarmConfig(
            n_drones=len(self.names), base_port=0, initial_positions_m=tuple(map(tuple, start.tolist())),
            arming_required=tuple(bool(d.get("arming_required")) for d in drones) or None))
        for k, drone in enumerate(drones):
            if drone.get("charge") is not None:
                self.swarm.set_battery_charge(k, float(drone["charge"]))
        self.obstacles = ObstacleField(read_obstacles_csv(obstacles) if obstacles else (), 0.0)
        self._obstacle_bodies = {o.name: ((*o.center_m, _obstacle_marker_z(o)), (0.0, 0.0, 0.0, 1.0))
                                 for o in self.obstacles.specs}
        self.collisions = 0
        self.scene = MocapScene(self.hand, extra_bodies=self._bodies,
                                config=SceneConfig(position_noise_m=noise_m, hand_name=layout.get("hand_body", "hand")))
        # No marker stream: the runtime reads rigid bodies only, and (as the README advises for
        # Motive) markers would quadruple the natnet decode cost of a large swarm.
        self.server = PausableMotiveServer(self.scene, FakeMotiveConfig(natnet_version=natnet_version, rate_hz=mocap_rate_hz,
                                                                    stream_markers=False))
        self.glove_kind = glove
        self.glove = None
        self._truth: list[list[float]] = []
        self._truth_lock = threading.Lock()

    def _bodies(self) -> dict:
        poses = self.swarm.body_poses(self.names)
        if self._obstacle_bodies:
            poses.update(self._obstacle_bodies)
        return poses

    def start(self) -> dict:
        """Start everything; returns how to reach it (URIs, ``[mocap]`` settings, ``[glove]`` settings)."""
        self.swarm.start()
        self.swarm.add_state_listener(self._record_truth, 0.02)
        self.server.start()
        info = {"uris": list(self.swarm.uris), "mocap": self.server.natnet_source_settings(),
                "drones": list(self.names), "formation": self.formation_spec, "glove": None}
        info["obstacles"] = [{"name": o.name, "radius_m": o.radius_m, "height_m": o.height_m}
                             for o in self.obstacles.specs]
        if self.glove_kind is not None:
            self.glove = SimGlove(self.glove_kind)
            info["glove"] = self.glove.settings
        return info

    def _record_truth(self, state) -> None:
        pos = np.asarray(state.pos_m)
        collision = np.zeros(len(pos))
        if len(self.obstacles):
            inside = self.obstacles.inside(pos)
            collision = np.where(inside.any(axis=1), inside.argmax(axis=1) + 1, 0)
        with self._truth_lock:
            self.collisions += int(np.count_nonzero(collision))
            self._truth.append([state.t_s, *pos.ravel().tolist(), *np.asarray(state.crashed, float).tolist(),
                                *np.asarray(collision, float).tolist(), *np.asarray(state.in_collision, float).tolist(),
                                *np.asarray(state.vbat_v, float).tolist(), time.monotonic()])

    def command(self, line: str) -> str:
        """Carry out one stdin command; returns a reply line."""
        words = line.split()
        if not words:
            return "ok"
        if words[0] == "hand":
            self.hand.trigger()
        elif words[0] == "lose-hand":
            self.hand.lose(float(words[1]))
        elif words[0] == "battery":
            self.swarm.set_battery_charge(int(words[1]), float(words[2]))
        elif words[0] == "kill-drone":
            self.swarm.set_responding(int(words[1]), False)
        elif words[0] == "kill-glove" and self.glove is not None:
            self.glove.kill()
        elif words[0] == "pause-mocap":
            self.server.pause(float(words[1]))
        elif words[0] == "kill-mocap":
            self.server.close()
        elif words[0] == "lose-body":
            self.scene.set_tracking_lost(words[1])
        elif words[0] == "restart-glove" and self.glove is not None:
            self.glove.emulator.reset()
        elif words[0] == "glove-noise" and self.glove is not None:
            self.glove.noise(int(words[1]))
        elif words[0] == "glove-status-delay" and self.glove is not None:
            self.glove._radio("glove-status-delay").set_status_delay(float(words[1]))
        elif words[0] == "glove-supply" and self.glove is not None:
            self.glove.emulator.set_supply_mv(int(words[1]))
        else:
            return f"error: unknown command {line.strip()!r}"
        return "ok"

    def close(self, out: Path | None = None) -> None:
        """Stop everything; with ``out``, write the true states (and glove motor events) there."""
        self._let_falling_drones_land()
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            names = self.names
            header = (["t_s"] + [f"{n}_{a}_m" for n in names for a in "xyz"] + [f"{n}_crashed" for n in names]
                      + [f"{n}_collision" for n in names] + [f"{n}_drone_collision" for n in names]
                      + [f"{n}_vbat_v" for n in names] + ["monotonic_s"])
            with self._truth_lock:
                rows = list(self._truth)
            with open(out / "truth.csv", "w") as f:
                f.write(",".join(header) + "\n")
                f.writelines(",".join(f"{v:.5f}" for v in r) + "\n" for r in rows)
        if self.glove is not None:
            self.glove.close(out)
        self.server.close()
        self.swarm.close()


    def _let_falling_drones_land(self, timeout_s: float = 1.5) -> None:
        """Keep simulating while a drone falls with its motors off, so the truth record shows it
        come down: a run cut by an emergency stop ends (and closes this world) within
        milliseconds of the cut, while a fall from 1 m takes 0.45 s."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            state = self.swarm.states()
            if not np.any(~state.motors_on & ~state.on_ground):
                break
            time.sleep(0.02)
        else:
            return
        # ... and until the truth record (a row every 20 ms) holds a state from after the touchdown:
        # a drone falls up to 9 cm between two rows, and a row from just before it hit the floor read
        # "cf4 still at 0.06 m" once (clean-clone CI at 15:13 UTC).
        while time.monotonic() < deadline:
            with self._truth_lock:
                if self._truth and self._truth[-1][0] >= state.t_s:
                    return
            time.sleep(0.005)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--formation", default="rhombus", help="rhombus, triangle, line:N or grid:RxC")
    parser.add_argument("--hand", default="sweep", help="sweep, figure8, hold, or a CSV of a recorded hand")
    parser.add_argument("--peak-speed", type=float, default=1.5, help="peak hand speed of synthetic profiles [m/s]")
    parser.add_argument("--mocap-rate", type=float, default=80.0, help="fake Motive frame rate [Hz] (paper: 80)")
    parser.add_argument("--natnet", default="4.1", help="NatNet version to stream (3.0, 3.1, 4.0, 4.1)")
    parser.add_argument("--glove", choices=("xbee", "serial", "none"), default="xbee")
    parser.add_argument("--noise", type=float, default=0.0, help="mocap position noise [m]")
    parser.add_argument("--out", type=Path, help="where to write truth.csv and the glove's motor events on quit")
    parser.add_argument("--obstacles", type=Path, help="obstacle CSV (name,x_m,y_m,...): streamed as bodies, "
                        "drones inside flagged as collisions")
    parser.add_argument("--layout", type=Path, help="a lab's drones and hand as JSON (swarmtouch run --sim)")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the world ends on "quit" (or its stdin closing)
    major, minor = (int(p) for p in args.natnet.split("."))
    world = SimWorld(formation=args.formation, hand=args.hand, peak_speed_mps=args.peak_speed,
                     mocap_rate_hz=args.mocap_rate, natnet_version=(major, minor),
                     glove=None if args.glove == "none" else args.glove, noise_m=args.noise, obstacles=args.obstacles,
                     layout=json.loads(args.layout.read_text()) if args.layout else None)
    try:
        print(json.dumps(world.start()), flush=True)
        for line in sys.stdin:
            if line.strip() == "quit":
                break
            print(world.command(line), flush=True)
        else:  # stdin closed without "quit": the runtime died
            time.sleep(ORPHAN_LINGER_S)
    finally:
        world.close(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
