"""A land during takeoff, the phase machine's part, in simulated time (``phase_sim``): at any
moment of the way up (the takeoff, the approach's legs) the next tick orders every drone down,
nothing lifts them after it, and the run ends only once each is seen on the floor.

How the link sizes that landing so that the firmware stops the motors on the floor:
``tests/crazyflie/test_land_during_takeoff.py`` (the simulator's firmware model) and
``test_land_during_takeoff_flight.py`` (end to end).
"""

from __future__ import annotations

import pytest

from tests.runtime.phase_sim import SimFlight, sim_config
from swarmtouch.runtime.core import GoTo, Land, LandAll, Phase, TakeOff
from swarmtouch.runtime.outcome import ExitCode


@pytest.mark.parametrize("after_s", [0.05, 0.3, 0.7, 1.2, 2.0], ids=lambda s: f"{s}s-into-takeoff")
def test_a_land_at_any_moment_of_the_way_up_lands_every_drone_and_nothing_lifts_them_after(after_s):
    flight = SimFlight(sim_config())
    flight.in_phase(Phase.TAKEOFF, after_s, lambda f: f.commands.append(LandAll("console")))
    flight.run()
    assert flight.exit_code == ExitCode.INTERRUPTED
    assert flight.phases() == ["preflight", "takeoff", "landing", "done"]
    (stop,) = flight.events_of("stop_requested")
    assert stop["phase"] == "takeoff" and stop["origin"] == "console"
    lands = [(t, o) for t, o in flight.orders if isinstance(o, Land)]
    assert len(lands) == 1 and lands[0][1].indices is None, lands
    landed_at = lands[0][0]
    assert landed_at - stop["t_s"] < flight.period_s  # the tick that took the request
    assert not [o for t, o in flight.orders if t >= landed_at and isinstance(o, (TakeOff, GoTo))]
    # Past the takeoff's 1 s the approach was under way: its first leg had gone out.
    assert any(isinstance(o, GoTo) for t, o in flight.orders if t < landed_at) == (after_s > 1.0)
    done = flight.events_of("phase")[-1]["t_s"]
    for i in range(len(flight.drones)):
        z = flight.z(i)
        t_down = next(t for t, h in zip(flight.truth_t, z) if t > landed_at and h <= flight.config.flight.landed_height_m)
        assert done >= t_down, f"the run ended at {done:.2f} s, drone {i} was seen down only at {t_down:.2f} s"
        assert z[-1] == 0.0 and not flight.drones[i].crashed
        assert flight.fastest_descent_mps(i) < 1.0
