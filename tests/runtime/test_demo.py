"""The demo end to end: the real runtime flies the simulated world through cflib, natnet and
digi-xbee, and the world's own records say what really happened."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.runtime.runtime_testkit import DRONES, NOMINAL_GUIDANCE_S, duties_just_after, first_step_duties

GUIDANCE_S = NOMINAL_GUIDANCE_S


@pytest.fixture
def nominal(nominal_demo):
    """The demo flight with the paper's sweep (conftest), shared by the tests below."""
    return nominal_demo


def test_the_run_goes_through_every_phase_and_completes(nominal):
    assert nominal.result.ok, nominal.summary()["faults"]
    assert nominal.summary()["phases"] == ["preflight", "takeoff", "guidance", "landing", "done"]
    assert nominal.summary()["faults"] == []
    assert nominal.summary()["guidance_s"] == pytest.approx(GUIDANCE_S, abs=0.5)


def test_all_four_drones_took_off_and_landed_without_crashing(nominal):
    for drone in DRONES:
        z = nominal.truth_z(drone)
        assert z.max() > 0.8, f"{drone} never flew (max height {z.max():.2f} m)"
        assert z[-1] < 0.05, f"{drone} did not land ({z[-1]:.2f} m at the end)"
        assert not nominal.truth[f"{drone}_crashed"].any()


def _sweep_window(run):
    """Ticks of guidance, and indices just before the fastest sweep and once the hand rested after it."""
    guidance = run.column("phase") == "guidance"
    t = run.column("t_s")[guidance]
    speed = np.abs(run.column("hand_vy_mps")[guidance])
    peak = int(np.nanargmax(speed))
    before = int(np.searchsorted(t, t[peak] - 1.0))
    resting = (speed < 0.02) & (t > t[peak])
    rested = np.flatnonzero(resting & (t > t[peak] + 1.0))
    assert rested.size, "the hand never rested after the sweep"
    end = int(rested[0])
    while end + 1 < len(t) and resting[end + 1]:
        end += 1  # the last tick of that rest: the formation has had all of it to settle
    return guidance, before, end


def test_the_drones_followed_the_hand(nominal):
    run = nominal.run
    guidance, before, rested = _sweep_window(run)
    hand_y = run.column("hand_y_m")[guidance]
    hand_move = hand_y[rested] - hand_y[before]
    assert abs(hand_move) > 0.8
    for drone in DRONES:
        pos_y = run.column(f"pos_{drone}_y_m")[guidance]
        goal_y = run.column(f"goal_{drone}_y_m")[guidance]
        move = pos_y[rested] - pos_y[before]
        assert np.sign(move) == np.sign(hand_move) and abs(move) > 0.7 * abs(hand_move), \
            f"{drone} moved {move:+.2f} m while the hand moved {hand_move:+.2f} m"
        # Goals lag the hand (impedance) and drones lag their goals (the firmware's PID), but
        # once the hand rests every drone settles on its goal.
        assert abs(pos_y[rested] - goal_y[rested]) < 0.1
        assert np.sqrt(np.mean((pos_y - goal_y) ** 2)) < 0.35
    assert nominal.summary()["tracking_error_m"]["cf1"]["rms"] < 0.35


def test_the_formation_stretched_along_the_fast_sweep_and_contracted_after(nominal):
    run = nominal.run
    guidance, before, rested = _sweep_window(run)
    deviation = run.column("deviation_pct")[guidance]
    speed = np.abs(run.column("hand_vy_mps")[guidance])
    assert np.nanmax(speed) > 1.0  # the paper's fast right-to-left sweep
    assert np.nanmax(deviation[before:rested]) > 20.0, "no stretch along the sweep"
    # Once the hand has rested the formation is back to nominal.
    assert abs(deviation[rested]) < 5.0


def test_the_glove_played_the_patterns_the_classifier_chose_in_order(nominal):
    sent = [e["pattern"] for e in nominal.run.events_of("pattern")]
    played = [e["pattern"] for e in nominal.run.events_of("glove_event") if e["event"] == "STARTED"]
    assert [p for p in sent if p != "none"] == played
    assert "EI" in played or "ED" in played  # the sweep extends the formation
    # The glove's motors, as the emulated firmware drove them, start each pattern's first step.
    t0 = nominal.run.events_of("start")[0]["monotonic_s"]
    for e in nominal.run.events_of("pattern"):
        if e["pattern"] != "none":
            assert duties_just_after(nominal.motors, t0 + e["t_s"], 0.1) == first_step_duties(e["pattern"])


def test_the_loop_kept_time_and_the_log_lost_no_tick(nominal):
    timing = nominal.summary()["timing"]
    # A tick's work outlasting the period is for bench/bench_runtime.py to measure; here, on a
    # shared loaded machine, only that it stays rare.
    assert timing["overruns"] <= timing["ticks"] // 100
    assert timing["latency_p50_ms"] < 5.0
    t = nominal.run.column("t_s")
    assert len(t) == timing["ticks"], "the log lost ticks"
    assert np.all(np.diff(t) < 0.5), "a stall longer than a loaded machine's"


def test_versions_json_names_the_code_and_every_firmware(nominal):
    import subprocess
    from importlib import metadata
    from pathlib import Path

    from swarmtouch import protocol

    versions = json.loads((nominal.result.run_dir / "versions.json").read_text())
    source = Path(__file__).resolve().parents[2]
    head = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert versions["git_commit"] == head and isinstance(versions["git_dirty"], bool)
    assert versions["packages"]["numpy"] == metadata.version("numpy")
    assert versions["packages"]["cflib"] == metadata.version("cflib") and len(versions["packages"]) > 20
    assert [d["uri"] for d in versions["drones"]] == [d["uri"] for d in nominal.run.config["drones"]]
    for drone in versions["drones"]:  # the simulator's firmware.revision0/1 and modified parameters
        assert drone["firmware_revision"] == "53574d540000" and drone["firmware_modified"] is False
        assert drone["protocol_version"] == 12
    assert versions["glove"]["firmware"] == ".".join(map(str, protocol.FIRMWARE_VERSION))
    assert versions["glove"]["schema_hash"] == f"0x{protocol.SCHEMA_HASH:08X}"

