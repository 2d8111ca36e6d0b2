"""A land during takeoff brings the drones gently to the floor, in simulated time.

The swarm link's own ``takeoff``/``land`` drive the simulator's firmware model
(``swarmtouch_sim.swarm.model.SwarmModel``: the high-level planner of ``planner.c``, the PID
cascade, the rigid bodies) through a high-level commander that calls it directly, so no clock, no
socket: the link's landing duration meets the firmware's rule that a finished landing plan stops
the motors wherever the drone is. The end-to-end flight with the demo's links is
``tests/runtime/test_land_during_takeoff_flight.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmtouch.links.crazyflie import CrazyflieSwarmLink
from swarmtouch.links.crazyflie.config import SwarmLinkConfig
from swarmtouch.links.crazyflie.drone import AIRBORNE, GROUNDED, LANDED, LANDING, PhaseRules, Telemetry
from swarmtouch_sim.swarm.config import SwarmConfig
from swarmtouch_sim.swarm.model import SwarmModel
from tests.runtime.runtime_testkit import GENTLE_LANDING_MPS


class _ModelCommander:
    """cflib's HighLevelCommander calls, carried out on drone ``i`` of the firmware model."""

    def __init__(self, model: SwarmModel, i: int) -> None:
        self.model, self.i = model, i

    def takeoff(self, height_m, duration_s, *_args, **_kw):
        self.model.hl_takeoff(self.i, height_m, None, duration_s)

    def land(self, height_m, duration_s, *_args, **_kw):
        self.model.hl_land(self.i, height_m, None, duration_s)

    def go_to(self, x, y, z, yaw, duration_s, relative=False, linear=False, *_args, **_kw):
        self.model.hl_go_to(self.i, np.array([x, y, z]), yaw, duration_s, relative=relative, linear=linear)

    def stop(self, *_args):
        self.model.hl_stop(self.i)


class _Now:
    """A drone sender that sends at once (the order is what the link posts)."""

    def post_command(self, _name, call):
        call()

    def flush(self, _timeout_s=0.0):
        return True


class _ModelDrone(PhaseRules):
    """What the swarm link needs of a connected drone, over the firmware model."""

    def __init__(self, model: SwarmModel, i: int) -> None:
        self.model, self.index, self.phase, self.streaming = model, i, GROUNDED, False
        self.sender = _Now()
        self.cf = type("Cf", (), {"high_level_commander": _ModelCommander(model, i), "commander": None})()

    def telemetry(self) -> Telemetry:
        return Telemetry(tuple(float(v) for v in self.model.est_pos_m[self.index]), 4.1, None, 0.0)


def _fly(takeoff_height_m: float, takeoff_s: float, land_after_s: np.ndarray):
    """Take off drones through the link and land drone ``k`` through it ``land_after_s[k]``
    later; per drone, its heights [m] and motors' state per physics step from its land on,
    and the link's landing duration [s]."""
    n = len(land_after_s)
    model = SwarmModel(SwarmConfig(n_drones=n, base_port=0, grid_spacing_m=1.0))
    link = CrazyflieSwarmLink([f"udp://model/{k}" for k in range(n)], SwarmLinkConfig())
    link._drones = drones = [_ModelDrone(model, k) for k in range(n)]
    landed_at = [None] * n
    durations = [0.0] * n
    z, on = [], []
    try:
        for _ in range(int(round(0.2 / model.dt_s))):
            model.step()
        link.takeoff(takeoff_height_m, takeoff_s, wait=False)
        t0 = model.t_s
        end_s = t0 + max(land_after_s) + 2.5 * takeoff_height_m / 0.4 + 6.0
        while model.t_s < end_s:
            for k in range(n):
                if landed_at[k] is None and model.t_s - t0 >= land_after_s[k]:
                    landed_at[k] = len(z)
                    durations[k] = link.land(indices=[k], wait=False)
            model.step()
            z.append(model.body.pos_m[:, 2].copy())
            on.append(model.motors_on.copy())
    finally:
        link._stop.set()  # releases the link's landing timers (their stop comes after the plan)
        for t in link._landing_timers:
            t.join(timeout=2.0)
    z, on = np.array(z), np.array(on)
    assert all(d.phase in (LANDED, LANDING) for d in drones)
    return [(z[landed_at[k]:, k], on[landed_at[k]:, k], durations[k]) for k in range(n)], model.dt_s


def _near_floor_descent_mps(z: np.ndarray, dt_s: float, below_m: float = 0.1) -> float:
    """The fastest descent [m/s] in the last ``below_m`` above the floor (the impact included)."""
    v = np.diff(z) / dt_s
    v = v[(z[:-1] > 0.0) & (z[:-1] <= below_m)]
    return float(-v.min()) if v.size else 0.0


@pytest.mark.parametrize("takeoff_height_m,takeoff_s", [(0.5, 1.0), (0.5, 2.0), (1.0, 2.0)],
                         ids=["quick-0.5m", "demo-0.5m", "1m"])
def test_a_land_at_any_moment_of_the_takeoff_descends_to_the_floor_before_the_motors_stop(takeoff_height_m,
                                                                                          takeoff_s):
    worst = []
    land_after = np.arange(0.1, takeoff_s + 0.8, 0.2)
    flights, dt = _fly(takeoff_height_m, takeoff_s, land_after)
    for land_after_s, (z, on, duration) in zip(land_after, flights):
        assert not on[-1], "the motors still run after the landing"
        stopped_at = int(np.argmin(on)) if not on.all() else len(on) - 1
        descent = _near_floor_descent_mps(z, dt)
        worst.append((descent, round(float(land_after_s), 1), z[stopped_at], duration))
        # Where the firmware stopped the motors (its landing plan ended) the drone is on the
        # floor or a few centimetres above it (a fall from 5 cm lands at 1 m/s), and it never came
        # down faster than a landing. Measured worst: 3.3 cm (0.5 m), 4.5 cm (1 m, a land just
        # after the takeoff's overshoot: as a landing from a 1 m hover); before the fix 9-34 cm.
        assert z[stopped_at] < 0.05, (f"land {land_after_s:.1f} s into the takeoff: the motors stopped "
                                      f"{z[stopped_at] * 100:.0f} cm up ({duration:.2f} s landing)")
        assert descent < GENTLE_LANDING_MPS, (f"land {land_after_s:.1f} s into the takeoff: {descent:.2f} m/s "
                                              f"near the floor ({duration:.2f} s landing)")
    print("worst (near-floor descent m/s, land after s, motors-off height m, landing s):", max(worst))


def test_a_landing_from_a_settled_hover_is_not_made_longer():
    # After the takeoff's plan (and its settling) the drone is where its setpoint is: the link
    # lands from the measured height at the landing speed, as before (1 m: 2.5 s).
    model = SwarmModel(SwarmConfig(n_drones=1, base_port=0))
    link = CrazyflieSwarmLink(["udp://model"], SwarmLinkConfig())
    drone = _ModelDrone(model, 0)
    link._drones = [drone]
    drone.phase, drone.hl_goal_z_m, drone.hl_goal_until_s = AIRBORNE, 1.0, -np.inf
    model.body.pos_m[0, 2] = 1.0
    model.estimator.reset(0, model.body.pos_m[0])
    try:
        assert link.land(wait=False) == pytest.approx(1.0 / SwarmLinkConfig().landing_speed_mps)
    finally:
        link._stop.set()
