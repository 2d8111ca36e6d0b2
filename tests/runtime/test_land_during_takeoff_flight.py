"""A Land all during takeoff, flown end to end: the demo's real links (cflib to the simulated
swarm), a Land from the console 0.7 s into the quick takeoff (the drones ~30 cm up and still
climbing, where a 1 s landing once stopped their motors 12-15 cm up), and the simulated world's
own record of how the drones came down. The same rule in simulated time, at every moment of the
takeoff: ``tests/crazyflie/test_land_during_takeoff.py``."""

from __future__ import annotations

import threading

from swarmtouch.runtime.outcome import ExitCode
from swarmtouch.runtime.runner import Phase
from tests.runtime.runtime_testkit import (DRONES, GENTLE_LANDING_MPS, QUICK_FLIGHT, check_run_files, demo,
                                           fastest_descent_mps)

LAND_AFTER_S = 0.7


def test_a_land_mid_takeoff_descends_to_the_floor_and_only_then_stops_the_motors(tmp_path):
    def on_phase(runtime, world, phase) -> None:
        if phase == Phase.TAKEOFF:
            timer = threading.Timer(LAND_AFTER_S, runtime.request_stop, args=("console",))
            timer.daemon = True
            timer.start()

    run = demo(tmp_path, guidance_s=3.0, actions=on_phase, flight=QUICK_FLIGHT, glove=False)
    assert run.result.exit_code == ExitCode.INTERRUPTED, run.result.summary["faults"]
    files = check_run_files(run.result.run_dir)
    (stop,) = files.events_of("stop_requested")
    assert stop["phase"] == "takeoff" and stop["origin"] == "console", stop
    assert run.result.summary["phases"] == ["preflight", "takeoff", "landing", "done"]
    truth = run.truth
    for drone in DRONES:
        z = truth[f"{drone}_z_m"]
        assert z.max() > 0.15, f"{drone} was only {z.max():.2f} m up when the land came: not mid-takeoff"
        assert z[-1] < 0.01, f"{drone} is still up ({z[-1]:.2f} m)"
        # All the way to the floor, the impact included (the fault matrix looks above 10 cm only).
        descent = fastest_descent_mps(truth, drone, above_m=0.0)
        assert descent < GENTLE_LANDING_MPS, f"{drone} came down at {descent:.2f} m/s: it dropped"
        assert not truth[f"{drone}_crashed"].any(), f"{drone} crashed"
