"""Run directories: written as the run goes, readable after a clean close or a crash."""

from __future__ import annotations

import json
import math
import shutil
import time

from mcap.reader import make_reader

from swarmtouch.runlog import RunLogWriter, load_run, mcap_messages, new_run_dir
from swarmtouch.runlog.writer import EVENT_TOPIC, MCAP_FLUSH_S, TICK_TOPIC

COLUMNS = ["t_s", "hand_vy_mps", "phase"]


def _write(path, ticks: int, close: bool = True) -> RunLogWriter:
    log = RunLogWriter(path, COLUMNS, 'name = "test"\n')
    for i in range(ticks):
        log.tick([i / 80, math.nan if i == 3 else -0.5 * i, "guidance"])
    log.event(0.05, "phase", name="landing")
    if close:
        log.close({"ticks": ticks})
    else:
        log.flush()  # what the writer thread does on its own within a few ticks
    return log


def test_run_directory_round_trips_ticks_events_config_and_summary(tmp_path):
    path = new_run_dir(tmp_path, "demo")
    _write(path, 10)
    run = load_run(path)
    assert run.config == {"name": "test"}
    assert run.summary == {"ticks": 10}
    assert run.column("t_s")[-1] == 9 / 80
    assert math.isnan(run.column("hand_vy_mps")[3])
    assert list(run.column("phase")) == ["guidance"] * 10
    assert run.events_of("phase") == [{"t_s": 0.05, "kind": "phase", "name": "landing"}]
    versions = json.loads((path / "versions.json").read_text())
    assert versions["protocol_schema"].startswith("0x") and "cflib" in versions


def test_mcap_holds_every_tick_and_event_as_json(tmp_path):
    path = new_run_dir(tmp_path, "demo")
    _write(path, 25)
    with open(path / "run.mcap", "rb") as f:
        messages = [(channel.topic, json.loads(message.data)) for _, channel, message in make_reader(f).iter_messages()]
    ticks = [m for topic, m in messages if topic == TICK_TOPIC]
    assert len(ticks) == 25
    assert ticks[3]["hand_vy_mps"] is None  # NaN is not JSON: written as null
    assert [m["kind"] for topic, m in messages if topic == EVENT_TOPIC] == ["phase"]


def test_a_crashed_run_loses_no_flushed_tick_or_event(tmp_path):
    path = new_run_dir(tmp_path, "crash")
    _write(path, 40, close=False)  # never closed, as after a crash
    with open(path / "ticks.csv", "a") as f:
        f.write("0.9,-1")  # a row cut short mid-write
    run = load_run(path)
    assert len(run.column("t_s")) == 40
    assert len(run.events) == 1
    assert run.summary == {}


def test_ticks_are_written_by_a_background_thread_without_waiting_for_the_disk(tmp_path):
    log = RunLogWriter(new_run_dir(tmp_path, "bg"), COLUMNS, "")
    for i in range(2000):
        log.tick([i / 80, 0.0, "guidance"])
    log.close()
    run = load_run(log.path)
    assert len(run.column("t_s")) == 2000
    assert run.column("t_s")[-1] == 1999 / 80


def test_new_run_dirs_never_collide(tmp_path):
    assert len({new_run_dir(tmp_path, "same") for _ in range(5)}) == 5


def test_mcap_is_on_disk_within_a_flush_period_without_close(tmp_path):
    """A hard kill loses at most the last MCAP_FLUSH_S of run.mcap: the file, read as it is on
    disk while the writer is still open (no summary, no index, no footer), holds every tick
    queued more than a flush period ago."""
    log = RunLogWriter(new_run_dir(tmp_path, "kill"), COLUMNS, "")
    try:
        for i in range(120):  # 1.5 s at 80 Hz
            log.tick([i / 80, 0.0, "guidance"])
            time.sleep(1 / 80)
        log.event(1.5, "fault", text="about to be killed")
        time.sleep(MCAP_FLUSH_S + 0.5)  # generous on a loaded machine
        snapshot = tmp_path / "snapshot.mcap"
        shutil.copy(log.path / "run.mcap", snapshot)  # what SIGKILL would leave now
        messages = mcap_messages(snapshot)
    finally:
        log.close()
    ticks = [m for topic, m in messages if topic == TICK_TOPIC]
    assert len(ticks) >= 120 - MCAP_FLUSH_S * 80
    assert [m["kind"] for topic, m in messages if topic == EVENT_TOPIC] == ["fault"]
    assert mcap_messages(log.path / "run.mcap")[-1][1]["kind"] == "fault"  # and whole after close
