"""The ``swarmtouch glove ...`` and ``swarmtouch sim glove`` commands, against the emulators."""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from swarmtouch import cli, protocol
from swarmtouch.links.glove.link import GloveLink
from swarmtouch.links.glove.config import parse_glove_config
from swarmtouch.links.glove.patterns import load_custom_patterns
from swarmtouch_sim.glove import GloveEmulator

from tests.glove_link.glove_helpers import serial_settings

ROOT = Path(__file__).resolve().parents[2]

SHORT_PATTERN = """
[[patterns]]
slot = 1
name = "blip"
steps = [
    { fingers = [3], level = "high", duration_ms = 40, gap_ms = 10 },
    { levels = ["low", "off", "off", "off", "low"], duration_ms = 30, gap_ms = 0 },
]
"""


def swarmtouch(*argv: str) -> int:
    return cli.main(list(argv))


def test_patterns_lists_every_builtin_with_its_steps(capsys):
    assert swarmtouch("glove", "patterns") == 0
    out = capsys.readouterr().out
    for name in protocol.BUILTIN_PATTERNS:
        assert re.search(rf"^  {name} \(id \d+\)", out, re.M)
    # The obstacle side patterns: "left" on thumb and index, "right" on ring and little.
    assert re.search(r"^  CL \(id 7\)  contracted constant   left   1:mid 300/600 ms  \|  2:mid", out, re.M)
    assert re.search(r"^  ER \(id 10\)  extended   constant   right  3:mid 300/600 ms  \|  4:mid", out, re.M)
    assert "3:low 200/600 ms  |  2:mid 4:mid 300/600 ms  |  1:high 5:high 300/600 ms" in out  # EI


def test_patterns_as_toml_load_back_as_the_same_steps(capsys, tmp_path):
    assert swarmtouch("glove", "patterns", "--toml") == 0
    path = tmp_path / "builtins.toml"
    path.write_text(capsys.readouterr().out)
    loaded = load_custom_patterns(path)
    builtins = sorted(protocol.BUILTIN_PATTERNS.values(), key=lambda p: p.id)
    assert [p.steps for p in loaded] == [p.steps for p in builtins[: protocol.MAX_CUSTOM_PATTERNS]]


def test_define_then_play_a_custom_pattern_over_serial(real_glove, tmp_path, capsys):
    path = tmp_path / "blip.toml"
    path.write_text(SHORT_PATTERN)
    assert swarmtouch("glove", "define", str(path), "--port", real_glove.port) == 0
    assert "slot 1 (blip): 2 steps, play it with `swarmtouch glove play custom1`" in capsys.readouterr().out
    mark = real_glove.mark()
    assert swarmtouch("glove", "play", "custom1", "--port", real_glove.port) == 0
    out = capsys.readouterr().out
    assert "STARTED   custom1" in out and "FINISHED  custom1" in out
    on = [(e.motor, e.duty) for e in real_glove.motor_events(mark) if e.duty]
    assert on == [(2, 212), (0, 128), (4, 128)]


def test_play_over_xbee_with_the_remote_address(real_glove, make_xbee, tmp_path, capsys):
    xbee = make_xbee(real_glove, api_mode=1)
    path = tmp_path / "blip.toml"
    path.write_text(SHORT_PATTERN)
    connection = ["--xbee", "--port", xbee.port, "--remote", f"{xbee.glove_address:016X}", "--api-mode", "1"]
    assert swarmtouch("glove", "define", str(path), *connection) == 0
    assert swarmtouch("glove", "play", "custom1", *connection) == 0
    assert "FINISHED  custom1" in capsys.readouterr().out
    assert xbee.counters()["transmit_requests"] >= 4


def test_status_shows_firmware_calibration_and_counters(stepped_glove, capsys):
    assert swarmtouch("glove", "status", "--port", stepped_glove.port) == 0
    out = capsys.readouterr().out
    assert f"glove firmware 1.0.0, protocol 0x{protocol.SCHEMA_HASH:08X}" in out
    assert re.search(r"^  thumb\s+128\s+170\s+212$", out, re.M)
    assert "calibration from defaults" in out and "watchdog_stops 0" in out


def test_calibrate_walks_every_motor_and_level_and_stores_the_duties(emulator_path, tmp_path, monkeypatch, capsys):
    eeprom = tmp_path / "eeprom.bin"
    # Each answer but Enter changes the duty (or replays) and plays the motor again.
    answers = ["+", "",          # thumb low: 128 -> 133, keep
               "",               # thumb mid: keep 170
               "230", "",        # thumb high: 212 -> 230, keep
               "r", "--", "",    # index low: feel it again, 128 -> 118, keep
               *[""] * 11]       # everything else as it was
    monkeypatch.setattr(sys, "stdin", io.StringIO("\n".join(answers) + "\n"))
    with GloveEmulator(clock="real", eeprom_path=eeprom, binary=emulator_path) as glove:
        assert swarmtouch("glove", "calibrate", "--pulse-ms", "20", "--step", "5", "--port", glove.port) == 0
        trials = [(e.motor, e.duty) for e in glove.motor_events() if e.duty]
    assert "saved in the glove's EEPROM" in capsys.readouterr().out
    assert trials[:6] == [(0, 128), (0, 133), (0, 170), (0, 212), (0, 230), (1, 128)]
    expected = [133, 170, 230, 118, 170, 212] + [128, 170, 212] * 3
    with GloveEmulator(clock="stepped", eeprom_path=eeprom, binary=emulator_path) as glove, \
            GloveLink(parse_glove_config(serial_settings(glove.port))) as link:
        link.connect()
        calibration = link.get_calibration()
    assert list(calibration.duty) == expected and calibration.source == protocol.CalibrationSource.EEPROM


def test_calibrate_quit_saves_nothing(stepped_glove, monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdin", io.StringIO("+\nq\n"))
    assert swarmtouch("glove", "calibrate", "--pulse-ms", "20", "--port", stepped_glove.port) == 1
    assert "nothing was saved" in capsys.readouterr().err


def test_missing_port_says_how_to_name_the_glove(capsys):
    assert swarmtouch("glove", "status") == 2
    assert "--port /dev/ttyACM0" in capsys.readouterr().err


def test_xbee_without_remote_says_where_to_find_the_address(capsys):
    assert swarmtouch("glove", "status", "--xbee", "--port", "/dev/null") == 2
    assert "--remote" in capsys.readouterr().err


def test_config_file_with_a_typo_names_the_key(tmp_path, capsys):
    path = tmp_path / "swarmtouch.toml"
    path.write_text('[glove]\ntransport = "serial"\nport = "/dev/ttyACM0"\nbaudrate = 57600\n')
    assert swarmtouch("glove", "status", "--config", str(path)) == 2
    assert "glove.baudrate: unknown key; did you mean 'baud'?" in capsys.readouterr().err


def test_pattern_file_error_is_reported_before_connecting(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('[[patterns]]\nslot = 0\nsteps = [ { fingers = [3], level = "loud" } ]\n')
    assert swarmtouch("glove", "define", str(path), "--port", "/dev/nonexistent") == 2
    assert "patterns[0] (custom0) steps[0].level: level 'loud': use one of off, low, mid, high" in capsys.readouterr().err


def test_unreachable_port_fails_with_the_links_advice(tmp_path, capsys):
    assert swarmtouch("glove", "play", "EI", "--port", str(tmp_path / "ttyACM7")) == 1
    assert "Check the cable" in capsys.readouterr().err


def _start_sim(*args: str) -> tuple[subprocess.Popen, list[str]]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
    process = subprocess.Popen([sys.executable, "-m", "swarmtouch", "sim", "glove", "--unpaced", *args],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    lines = []
    for line in process.stdout:
        lines.append(line)
        if "Ctrl-C to stop" in line:
            return process, lines
    raise AssertionError(f"sim glove did not start: {''.join(lines)} {process.stderr.read()}")


def _stop_sim(process: subprocess.Popen) -> int:
    process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=10)
    finally:
        process.stdout.close()
        process.stderr.close()


@pytest.mark.parametrize("api_mode", ["1", "2"])
def test_sim_glove_xbee_prints_a_command_line_that_works(api_mode, capsys):
    process, lines = _start_sim("--xbee", "--api-mode", api_mode)
    try:
        command = next(line for line in lines if "swarmtouch glove play EI --xbee" in line).split()
        connection = command[command.index("--xbee"):]
        assert swarmtouch("glove", "status", *connection) == 0
        assert "glove firmware 1.0.0" in capsys.readouterr().out
    finally:
        assert _stop_sim(process) == 0


def test_sim_glove_serial_prints_its_port_and_motor_changes(capsys):
    process, lines = _start_sim()
    try:
        port = next(line for line in lines if "swarmtouch glove play EI --port" in line).split()[-1]
        assert swarmtouch("glove", "stop", "--port", port) == 0
    finally:
        assert _stop_sim(process) == 0


def test_ctrl_c_ends_a_looping_play_and_stops_the_motors(real_glove):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
    process = subprocess.Popen([sys.executable, "-m", "swarmtouch", "glove", "play", "EC", "--repeat", "0",
                                "--port", real_glove.port], stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        assert "until Ctrl-C" in process.stdout.readline() + process.stdout.readline()
        real_glove.wait_for(lambda events: any(e.duty for e in events), timeout_s=5.0)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=10) == 0
        exited_ms = real_glove.now_ms()
    finally:
        if process.poll() is None:  # never leave it holding the pty for the tests that follow
            process.kill()
            process.wait()
        process.stdout.close()
    assert real_glove.duties() == (0,) * protocol.MOTOR_COUNT
    # Stopped by the host's Stop, not by the watchdog: the motors went off before the host was
    # gone. (The watchdog also counts a stop 1 s after the host's last frame, motors off or not,
    # so its counter read after the exit depends on how loaded the machine is.)
    off_ms = real_glove.motor_events()[-1].t_ms
    assert off_ms <= exited_ms, f"motors off at {off_ms} ms, after the host exited at {exited_ms} ms: the watchdog's"
