"""Flight keys (runtime/keys.py): the pure key core in simulated time, the key shell on a real pty
(cbreak mode while it reads, the terminal's modes back after), no terminal said once, and a real
``swarmtouch demo`` in a pty driven by hold, resume and the guarded emergency stop."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import termios
import time

import pytest

from swarmtouch.runtime.keys import KeyCore, KeyShell
from swarmtouch.runtime.outcome import ExitCode

from tests.runtime.runtime_testkit import QUICK_DEMO_ARGS


def test_core_maps_keys_and_guards_the_emergency_stop():
    core = KeyCore()
    assert core.press("l", 0.0).command == "land" and core.press("L", 0.0).command == "land"
    assert core.press("h", 0.0).command == "hold" and core.press("r", 0.0).command == "resume"
    assert core.press("x", 0.0) is None
    first = core.press("e", 10.0)
    assert first.command is None and "press e again within 1 s" in first.text
    assert core.press("e", 10.9).command == "emergency_stop"
    # Too slow, or another key in between: no stop.
    core.press("e", 20.0)
    assert core.press("e", 21.2).command is None     # this one arms it again
    assert core.press("h", 21.5).command == "hold"
    assert core.press("e", 21.6).command is None


class FakeRuntime:
    def __init__(self) -> None:
        self.calls = []

    def request_stop(self, origin):
        self.calls.append(("land", origin))

    def emergency_stop(self, origin):
        self.calls.append(("emergency_stop", origin))
        return True

    def request_hold(self, origin):
        self.calls.append(("hold", origin))

    def request_resume(self, origin):
        self.calls.append(("resume", origin))
        return "resume: nothing is held (now guidance)"


def wait_for(condition, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not condition():
        time.sleep(0.02)
    return condition()


def test_shell_reads_single_keys_from_a_pty_and_restores_the_terminal():
    master, slave = os.openpty()
    try:
        before = termios.tcgetattr(slave)
        runtime, lines = FakeRuntime(), []
        shell = KeyShell(runtime, fd=slave, say=lines.append).start()
        assert shell.active and not termios.tcgetattr(slave)[3] & termios.ICANON   # cbreak: no Enter needed
        os.write(master, b"h")
        assert wait_for(lambda: ("hold", "keys") in runtime.calls)
        os.write(master, b"r")
        assert wait_for(lambda: any("nothing is held" in line for line in lines))
        os.write(master, b"\x1b[Ae")        # an arrow key's escape sequence is no key; then e once
        assert wait_for(lambda: any("press e again" in line for line in lines))
        assert ("emergency_stop", "keys") not in runtime.calls
        os.write(master, b"e")
        assert wait_for(lambda: ("emergency_stop", "keys") in runtime.calls)
        os.write(master, b"l")
        assert wait_for(lambda: ("land", "keys") in runtime.calls)
        shell.close()
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)


def test_shell_without_a_terminal_says_so_once_and_goes_on():
    read, write = os.pipe()
    try:
        lines = []
        shell = KeyShell(FakeRuntime(), fd=read, say=lines.append).start()
        assert not shell.active and lines == ["keys: stdin is not a terminal, so no flight keys "
                                              "(Ctrl-C or SIGTERM lands)"]
        shell.close()
    finally:
        os.close(read)
        os.close(write)


def read_until(master: int, text: str, out: list[str], timeout_s: float = 90.0) -> None:
    """Read the pty until ``text`` appears in what is read from now on."""
    start = len("".join(out))
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in "".join(out)[start:]:
            return
        ready, _, _ = select.select([master], [], [], 0.2)
        if ready:
            try:
                out.append(os.read(master, 4096).decode("utf-8", "replace"))
            except OSError:
                break
    raise AssertionError(f"no {text!r} within {timeout_s} s:\n" + "".join(out)[-3000:])


def test_demo_in_a_pty_holds_resumes_and_stops_on_the_double_e(tmp_path):
    master, slave = os.openpty()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    process = subprocess.Popen([sys.executable, "-m", "swarmtouch", "demo", "--guidance", "60", "--no-glove",
                                *QUICK_DEMO_ARGS, "--runs", str(tmp_path)], stdin=slave, stdout=slave, stderr=slave, env=env,
                               start_new_session=True)
    os.close(slave)
    out: list[str] = []
    try:
        read_until(master, "] guidance", out)
        assert "\nkeys: l land, e e stop motors, h hold, r resume" in "".join(out)
        os.write(master, b"h")
        read_until(master, "] hold", out)
        os.write(master, b"r")
        read_until(master, "key r: resuming guidance", out)
        read_until(master, "[keys: l land", out)  # the status line shows the keys
        os.write(master, b"e")
        read_until(master, "press e again within 1 s", out)
        time.sleep(1.3)                      # too late: the next e only arms it again
        os.write(master, b"e")
        time.sleep(0.2)
        os.write(master, b"e")
        read_until(master, "emergency stop: motors cut by the e key pressed twice", out)
        assert process.wait(60) == ExitCode.EMERGENCY_STOP
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        os.close(master)
    text = "".join(out)
    assert text.count("key e: press e again") == 2
    run_dir = next(p for p in tmp_path.iterdir() if p.is_dir() and not p.name.startswith("."))
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    commands = [(e["command"], e["origin"]) for e in events if e["kind"] == "command"]
    assert commands == [("hold", "keys"), ("resume", "keys")], text[-3000:]
    phases = [e["name"] for e in events if e["kind"] == "phase"]
    assert phases[phases.index("guidance"):][:3] == ["guidance", "hold", "guidance"]
