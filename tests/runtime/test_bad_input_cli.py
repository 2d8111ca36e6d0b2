"""Bad input through the real command line: one line on stderr naming what to fix, no traceback,
exit code 1 (config or input) or 2 (usage), and nothing written."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from swarmtouch import cli

EXAMPLE = Path(__file__).resolve().parents[2] / "host" / "swarmtouch" / "configs" / "paper_lab.toml"


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def run_cli(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "swarmtouch", *args], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})


def written(tmp_path: Path, *keep: Path) -> list[Path]:
    """Everything under tmp_path except the inputs the test wrote."""
    return sorted(p for p in tmp_path.rglob("*") if p not in keep)


# ---------------------------------------------------------------------------------- swarmtouch run

@pytest.mark.parametrize("content, message", [
    (b"[run]\nname = \"caf\xe9\"\n", r"not UTF-8 text \(byte 0xe9 at offset 17\); save the config as UTF-8"),
    (bytes(range(256)) * 4, r"not UTF-8 text \(byte 0x80 at offset 128\)"),
    (b"\x00\x01garbage = = =", r"not valid TOML"),
    (EXAMPLE.read_bytes().replace(b'log_dir = "runs"', b"log_dir = 5"),
     r"run\.log_dir: must be a directory path in quotes, like log_dir = \"runs\", got 5"),
    (EXAMPLE.read_bytes().replace(b'log_dir = "runs"', b'log_dir = "/proc/swarmtouch-runs"'),
     r"run\.log_dir: cannot write to /proc/swarmtouch-runs"),
    (EXAMPLE.read_bytes().replace(b'log_dir = "runs"', b'log_dir = "plain-file/runs"'),
     r"run\.log_dir: plain-file/runs cannot be a directory \(plain-file is a file\)"),
    (EXAMPLE.read_bytes().replace(b"connect_timeout_s = 10.0", b"connect_timeout_s = inf"),
     r"swarm_link\.connect_timeout_s: must be a finite number"),
])
def test_run_refuses_a_bad_config_file_in_one_line(tmp_path, capsys, monkeypatch, content, message):
    assert b'log_dir = "runs"' in EXAMPLE.read_bytes()
    monkeypatch.chdir(tmp_path)
    config = tmp_path / "lab.toml"
    config.write_bytes(content)
    (tmp_path / "plain-file").write_text("not a directory\n")
    assert cli.main(["run", "--config", str(config)]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    line = one_line(err)
    assert re.search(message, line), line
    assert written(tmp_path, config, tmp_path / "plain-file") == []


def test_a_bom_in_a_config_file_is_accepted(tmp_path):
    from swarmtouch.paramsets import read_toml

    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf[run]\nname = \"bom\"\n")
    assert read_toml(path) == {"run": {"name": "bom"}}


def test_run_refuses_a_bad_config_in_a_real_process_without_a_traceback(tmp_path):
    config = tmp_path / "lab.toml"
    config.write_bytes(os.urandom(64) + b"\xff\xfe")
    result = run_cli(tmp_path, "run", "--config", str(config))
    assert result.returncode == 1
    assert "not UTF-8 text" in one_line(result.stderr) and str(config) in result.stderr
    assert written(tmp_path, config) == []


# ---------------------------------------------------------------------------------- swarmtouch demo

DEMO_ERRORS = [
    (["--hand", "circle"], 2, r"--hand 'circle': neither a hand profile \(sweep, figure8, hold\) nor an existing file"),
    (["--hand", "missing.csv"], 2, r"--hand 'missing.csv': neither a hand profile"),
    (["--guidance", "-1"], 2, r"--guidance: must be >= 0 and <= 86400, got -1\.0 \(0 = until Ctrl-C\)"),
    (["--guidance", "inf"], 2, r"--guidance: must be a finite number"),
    (["--peak-speed", "0"], 2, r"--peak-speed: must be > 0 and <= 5"),
    (["--takeoff", "0"], 2, r"--takeoff: must be > 0 and <= 60, got 0\.0"),
    (["--approach", "nan"], 2, r"--approach: must be a finite number"),
    (["--hand", "binary.csv"], 1, r"--hand: binary.csv: not a UTF-8 text CSV"),
    (["--hand", "notes.csv"], 1, r"--hand: notes.csv: not a recording format this version reads"),
    (["--runs", "/proc/swarmtouch-runs"], 1, r"--runs: cannot write to /proc/swarmtouch-runs"),
]


def _demo_inputs(tmp_path: Path) -> tuple[Path, Path]:
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"t_s,x_m\n" + bytes(range(128, 256)))
    notes = tmp_path / "notes.csv"
    notes.write_text("shopping list\n")
    return binary, notes


@pytest.mark.parametrize("args, code, message", DEMO_ERRORS)
def test_demo_start_up_errors_are_one_line_before_anything_starts(tmp_path, capsys, monkeypatch, args, code, message):
    monkeypatch.chdir(tmp_path)
    inputs = _demo_inputs(tmp_path)
    assert cli.main(["demo", *args]) == code
    out, err = capsys.readouterr()
    assert out == ""
    line = one_line(err)
    assert line.startswith("swarmtouch demo: ")
    assert re.search(message, line), line
    assert written(tmp_path, *inputs) == []  # no runs/, no .world/, no .toc-cache


@pytest.mark.parametrize("args, code", [(["--hand", "circle"], 2), (["--hand", "binary.csv"], 1)])
def test_demo_start_up_errors_in_a_real_process_have_no_traceback(tmp_path, args, code):
    inputs = _demo_inputs(tmp_path)
    result = run_cli(tmp_path, "demo", *args)
    assert result.returncode == code
    assert result.stdout == ""
    assert one_line(result.stderr).startswith("swarmtouch demo: --hand")
    assert written(tmp_path, *inputs) == []
