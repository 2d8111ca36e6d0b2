"""The fault matrix end to end: one run per kind of link, the fault injected into the demo's
simulated world, ending as the README's fault table says.

Every row of the fault table runs in simulated time against the phase machine
(``test_phase_machine.py``: exit codes, events, fault lines, counters, the drones' fate); these
rows keep what only the real links and processes can show: signals and the exit code of a real
``swarmtouch demo`` process, a SIGKILL's logs, the glove link's counters over the XBee emulator,
the motion capture (natnet) dying, a drone's cflib link dying, the whole world dying.

Per row: the run ends within 10 s of its end condition (the fault, or the plan's end for a fault
the flight rides through) with the documented exit code; every drone that flew is landed (or
cut, as documented), by the simulated world's own record; ticks.csv, events.jsonl, run.mcap and
summary.json all parse, and the events name the fault.

Rows marked ``as_process`` run ``swarmtouch demo`` as a process (SIGKILL, and one Ctrl-C for the
command's own exit code); the others run the demo in this process, with a quicker takeoff and
preflight (the landings are the link's, judged as above), and
inject through the world's commands or a signal to this process (the runtime's handlers are
installed while it runs); their exit code is ``RunResult.exit_code``, the very value
the demo command returns.
"""

from __future__ import annotations

import os
import re
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pytest

from tests.runtime.runtime_testkit import (QUICK_FLIGHT, QUICK_PREFLIGHT, DRONES, check_run_files, demo, demo_process,
                                           fastest_descent_mps, only_run_dir, read_truth, wait_for_line)
from swarmtouch.runlog import mcap_messages
from swarmtouch.runlog.writer import TICK_TOPIC
from swarmtouch.runtime.outcome import ExitCode
from swarmtouch.runtime.runner import Phase

#: Guidance of a row [s]: short, the faults come 1 s into it.
GUIDANCE_S = 3.0
INJECT_S = 1.0
#: The run must end within this of its end condition [s] (issue 11).
END_WITHIN_S = 10.0
LANDED, CUT, DOWN = "landed", "cut", "down"  # gently (< 1 m/s), falling (> 2 m/s), on the ground either way


@dataclass
class Row:
    """One fault: how to inject it, and how the run must end."""

    id: str
    inject: Callable | str  # world command(s) ("a; b"), a callable(world), or signal names ("SIGINT SIGINT")
    code: int
    event: str  # regex that some event line ("kind: text/by/...") must match
    drones: dict[str, str] = field(default_factory=lambda: dict.fromkeys(DRONES, LANDED))
    ends_run: bool = True  # the end condition is the fault itself (else the plan's end)
    guidance_s: float = GUIDANCE_S
    phase: Phase = Phase.GUIDANCE  # injected INJECT_S after this phase starts
    check: Callable | None = None  # extra assertions on (run, truth)
    as_process: bool = False  # run `swarmtouch demo` as a process (else in this process)


def _goals_held(run, mask, drones) -> None:
    for drone in drones:
        goal = np.stack([run.column(f"goal_{drone}_{a}_m") for a in "xyz"], axis=1)[mask]
        assert np.ptp(goal, axis=0).max() < 1e-9, f"{drone}'s goal moved while it should hold"


def _others_held(run, truth) -> None:
    hold = run.column("phase") == "hold"
    assert hold.sum() > 40
    _goals_held(run, hold, DRONES[:3])


def _figures_left_for_later(run, truth) -> None:
    # Ctrl-C means "stop now": the demo does not keep the user waiting for its figures.
    assert not (run.path / "plots").exists()


def _latency_counts_ticks_only(run, truth) -> None:
    # The motion capture died mid-flight: the percentiles are over ticks with a fresh frame (no
    # stale frame's age), and the silence is reported on its own.
    timing = run.summary["timing"]
    assert timing["latency_max_ms"] < 100, timing
    assert timing["mocap_silent_s"] > 1.0 and timing["mocap_longest_gap_ms"] > 1000


def _glove_counters(run) -> dict:
    (counters,) = run.events_of("glove_link")  # written once, as the run closes its links
    return counters


def _glove_faults(run) -> list[str]:
    return [e["text"] for e in run.events_of("fault") if "glove" in e["text"]]


def _glove_restarted_once(run, truth) -> None:
    counters = _glove_counters(run)
    assert counters["glove_restarts"] == 1 and counters["link_losses"] == 0, counters
    assert len(_glove_faults(run)) == 1, _glove_faults(run)


def _noise_and_slow_status_ridden_through(run, truth) -> None:
    # The firmware answers each foreign-schema frame with its Identity: answers, not restarts;
    # a late XBee Transmit Status resends nothing over a newer command and loses no link.
    counters = _glove_counters(run)
    assert counters["identity_replies"] >= 1 and counters["glove_restarts"] == 0, counters
    assert counters["link_losses"] == 0 and counters["delivery_failures"] == 0, counters
    assert _glove_faults(run) == [], _glove_faults(run)


ROWS = [
    Row("sigint", "SIGINT", ExitCode.INTERRUPTED, r"stop_requested: .*interrupt.*SIGINT", check=_figures_left_for_later,
        as_process=True),
    # In this process: the runtime's own handlers (swarmtouch.signals) cut the motors through cflib.
    Row("second-sigint", "SIGINT SIGINT", ExitCode.EMERGENCY_STOP, r"fault: emergency stop",
        drones=dict.fromkeys(DRONES, CUT)),
    # The runtime cannot act: each drone's firmware watchdog stops its motors (README).
    Row("sigkill", "SIGKILL", -signal.SIGKILL, "", drones=dict.fromkeys(DRONES, DOWN), as_process=True),
    Row("glove-restarted", "restart-glove", ExitCode.COMPLETED, r"fault: the glove restarted", ends_run=False,
        check=_glove_restarted_once),
    Row("glove-line-noise-and-xbee-slow-status", "glove-noise 3000; glove-status-delay 0.8", ExitCode.COMPLETED,
        r"^glove_link: ", ends_run=False, check=_noise_and_slow_status_ridden_through),
    Row("mocap-killed", "kill-mocap", ExitCode.FAULT, r"fault: drone cf\d lost .*every drone is lost",
        check=_latency_counts_ticks_only),
    Row("drone-link-lost", "kill-drone 3", ExitCode.FAULT, r"fault: drone cf4 lost .*link", ends_run=False,
        drones={**dict.fromkeys(DRONES[:3], LANDED), "cf4": DOWN}, check=_others_held),
    Row("swarm-simulator-killed", lambda world: world.kill(), ExitCode.FAULT, r"every drone is lost",
        drones={}),
]


def _event_lines(run) -> list[str]:
    return [f"{e['kind']}: " + " ".join(str(v) for k, v in e.items() if k not in ("kind", "t_s")) for e in run.events]


def _check_drones(row: Row, truth) -> None:
    if not row.drones:
        return  # the world died with its record
    assert truth is not None, "the world wrote no truth.csv"
    for drone, how in row.drones.items():
        z = truth[f"{drone}_z_m"]
        assert z.max() > 0.1, f"{drone} never flew"
        assert z[-1] < 0.05, f"{drone} is still up ({z[-1]:.2f} m)"
        if how == LANDED:
            # Gently down (a land during takeoff, to the floor: test_land_during_takeoff_flight.py).
            descent = fastest_descent_mps(truth, drone, above_m=0.1)
            assert descent < 1.0, f"{drone} dropped ({descent:.1f} m/s), it should have landed"
            assert not truth[f"{drone}_crashed"].any(), f"{drone} crashed"
        elif how == CUT:
            descent = fastest_descent_mps(truth, drone)
            assert descent > 2.0, f"{drone} came down at {descent:.1f} m/s: its motors were not cut"


def _run_in_process(row: Row, tmp_path):
    injected: list[float] = []

    def inject(world) -> None:
        injected.append(time.monotonic())
        if callable(row.inject):
            row.inject(world)
        elif row.inject.startswith("SIG"):
            for name in row.inject.split():
                os.kill(os.getpid(), getattr(signal, name))
                time.sleep(0.3)
        else:
            for command in row.inject.split(";"):
                world.command(command)

    def on_phase(runtime, world, phase) -> None:
        if phase == row.phase:
            timer = threading.Timer(INJECT_S, inject, args=(world,))
            timer.daemon = True
            timer.start()

    run = demo(tmp_path, guidance_s=row.guidance_s, actions=on_phase, flight=QUICK_FLIGHT, swarm_link=QUICK_PREFLIGHT)
    ended = time.monotonic()
    assert injected, (f"the fault was never injected: phases {run.result.summary['phases']}, "
                      f"faults {run.result.summary['faults']}")
    end_condition = injected[0] if row.ends_run else injected[0] - INJECT_S + row.guidance_s
    return run.result.exit_code, end_condition, ended, run.result.run_dir, run.truth


def _run_as_process(row: Row, tmp_path):
    process = demo_process(tmp_path, 60.0)
    try:
        wait_for_line(process, f"] {row.phase.value}")
        time.sleep(INJECT_S)
        sent = time.monotonic()
        for name in row.inject.split():
            process.send_signal(getattr(signal, name))
            time.sleep(0.3)
        process.communicate(timeout=60)
        ended = time.monotonic()
    finally:
        process.kill()
        process.wait()
    run_dir = only_run_dir(tmp_path)
    if row.inject == "SIGKILL":
        # The orphaned world goes on for a while, then writes its record where the demo left it.
        truth_path = tmp_path / ".world" / "truth.csv"
        deadline = time.monotonic() + 30
        while not truth_path.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(0.5)  # let it finish writing
        truth = read_truth(truth_path)
    else:
        truth = read_truth(run_dir / "world_truth.csv")
    return process.returncode, sent, ended, run_dir, truth


@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_fault(row: Row, tmp_path):
    code, end_condition, ended, run_dir, truth = (_run_as_process if row.as_process else _run_in_process)(row, tmp_path)
    killed = row.inject == "SIGKILL"
    run = check_run_files(run_dir, killed=killed)
    assert code == row.code, f"exit code {code}, expected {row.code}; faults: {run.summary.get('faults')}"
    assert ended - end_condition < END_WITHIN_S, (
        f"the run ended {ended - end_condition:.1f} s after its end condition "
        f"({end_condition - run.events_of('start')[0]['monotonic_s']:.2f} s into the run); events: "
        + "; ".join(f"{e['t_s']:.2f} {line}" for e, line in zip(run.events, _event_lines(run))
                    if e["kind"] in ("phase", "fault", "end")))
    if killed:  # the logs hold the flight up to the kill: ticks.csv to the last tick, run.mcap to 1 s before
        flight_s = end_condition - run.events_of("start")[0]["monotonic_s"]
        assert run.column("t_s")[-1] > flight_s - 0.5
        last_mcap = max(m["t_s"] for topic, m in mcap_messages(run_dir / "run.mcap") if topic == TICK_TOPIC)
        assert last_mcap > flight_s - 1.0, f"run.mcap ends {flight_s - last_mcap:.1f} s before the kill"
    else:
        assert run.summary["exit_code"] == row.code
        assert run.summary["phases"][-1] == ("landing" if code == ExitCode.EMERGENCY_STOP else "done")
        assert any(re.search(row.event, line) for line in _event_lines(run)), _event_lines(run)
    _check_drones(row, truth)
    if row.check is not None:
        row.check(run, truth)

