"""The shell only translates: signals, remote panels and keys become the phase machine's
commands (no flight here: the flights are test_phase_machine.py's and test_fault_matrix.py's),
and the core itself touches no thread, socket, signal, file or clock."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from swarmtouch.runtime.config import load_runtime_config
from swarmtouch.runtime.core import HoldGuidance, LandAll, LandDrone, LinkLost, ResumeGuidance
from swarmtouch.runtime.core.io import GloveNote
from swarmtouch.runtime.runner import Runtime

REPO = Path(__file__).resolve().parents[2]
CORE = REPO / "host/swarmtouch/runtime/core"
#: What the phase machine must not use: the shell owns threads, sockets, signals, files, the clock.
IMPURE = {"threading", "time", "socket", "signal", "subprocess", "os", "pathlib", "asyncio", "select", "io",
          "shutil", "multiprocessing", "concurrent", "logging"}


@pytest.fixture
def runtime():
    return Runtime(load_runtime_config(REPO / "host/swarmtouch/configs/paper_lab.toml"), console=None)


def test_ctrl_c_once_lands_with_the_signal_name(runtime):
    runtime._interrupt(1, "SIGTERM")
    runtime._interrupt(2, "SIGINT")  # no swarm yet: nothing to cut, nothing queued
    assert runtime._take_notes() == ((), (), (LandAll("terminal", "SIGTERM"),))
    # With a swarm the second press cuts at once: test_fault_matrix.py's second-sigint row.


def test_commands_from_any_thread_reach_the_machine_in_order(runtime):
    assert runtime.emergency_stop("console") is False  # before the swarm connects
    runtime.request_stop("foxglove")
    runtime.command(HoldGuidance("keys"))
    runtime.command(ResumeGuidance("keys"))
    runtime.command(LandDrone(2, "battery 3.0 V"))
    runtime._on_drone_link_lost(type("Event", (), {"index": 1, "__str__": lambda self: "silent"})())
    runtime._on_glove_lost("port vanished")
    lost, glove, commands = runtime._take_notes()
    assert lost == (LinkLost(1, "silent"),) and glove == (GloveNote("lost", {"reason": "port vanished"}),)
    assert commands == (LandAll("foxglove"), HoldGuidance("keys"), ResumeGuidance("keys"),
                        LandDrone(2, "battery 3.0 V"))


def test_the_keys_hold_and_resume_queue_commands_or_answer_why_not(runtime):
    from swarmtouch.runtime.core import Phase

    assert runtime.request_hold("keys") == "hold: only during guidance (now preflight)"
    assert runtime.request_resume("keys") == "resume: nothing is held (now preflight)"
    runtime.core.phase = Phase.GUIDANCE
    assert runtime.request_hold("keys") is None
    runtime.core.phase, runtime.core._hold_origin = Phase.HOLD, "keys"
    assert runtime.request_resume("keys") is None
    runtime.core._hold_origin = None  # a fault's hold (a drone lost or landed): not the operator's
    assert runtime.request_resume("keys") == "resume: the formation holds because a drone left it; land (l)"
    assert runtime._take_notes()[2] == (HoldGuidance("keys"), ResumeGuidance("keys"))


def test_the_console_reads_the_machine_state_through_the_runtime(runtime):
    runtime.core.phase_started_s = 12.5
    runtime.core.active[0] = False
    state = runtime.live_state(0.0)
    assert state.phase_started_s == 12.5 and not state.active[0] and state.active is not runtime.core.active


def test_the_core_imports_no_thread_socket_signal_file_or_clock():
    for path in CORE.glob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            bad = [n for n in names if n.split(".")[0] in IMPURE]
            assert not bad, f"{path.name} imports {bad}: the phase machine must stay pure"
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                assert node.func.id != "open", f"{path.name} opens a file"
