"""``swarmtouch formation``: check a formation or a config from the command line."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from swarmtouch.cli import main

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("spec, expected", [
    ("rhombus", "formation 'rhombus': 4 drones, 5 impedance links, chain depth 3"),
    ("triangle", "formation 'triangle': 3 drones, 4 impedance links"),
    ("line:3", "formation 'line3': 3 drones"),
    ("grid:2x3", "formation 'grid2x3': 6 drones, 8 impedance links"),
])
def test_a_builtin_is_shown_with_its_geometry_and_response(spec, expected, capsys):
    assert main(["formation", spec]) == 0
    out = capsys.readouterr().out
    assert expected in out
    assert "steady lag per link at hand speed 0.5 m/s: 0.167 m" in out


def test_a_config_file_is_checked_with_its_controller_section(tmp_path, capsys):
    path = tmp_path / "flight.toml"
    path.write_text(textwrap.dedent("""
        [formation]
        builtin = "line"
        n = 2
        [controller.classifier]
        metric = "span"
    """))
    assert main(["formation", str(path)]) == 0
    assert "classifier: span, nominal 0.500 m" in capsys.readouterr().out


@pytest.mark.parametrize("spec, message", [
    ("star", "neither a built-in formation"),
    ("grid:3", "give the size as line:N or grid:ROWSxCOLS"),
    ("rhombus:4", "rhombus takes no size"),
    ("line:0", "line:0: n: must be >= 1"),
    ("grid:2x3x4", "give the size as line:N or grid:ROWSxCOLS"),
    ("line:", "give the size as line:N"),
])
def test_a_bad_spec_exits_1_saying_what_to_do(spec, message, capsys):
    assert main(["formation", spec]) == 1
    assert message in capsys.readouterr().err


def test_a_broken_config_is_refused_by_the_real_command(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('[formation]\nbuiltin = "rhombus"\n[controller.safety]\nmax_goal_stp_m = 1\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")])}
    result = subprocess.run([sys.executable, "-m", "swarmtouch", "formation", str(path)],
                            capture_output=True, text=True, env=env, timeout=60)
    assert result.returncode == 1
    assert "controller.safety.max_goal_stp_m: unknown key; did you mean 'max_goal_step_m'?" in result.stderr


def test_the_short_names_are_the_builtins_and_the_cli_starts_without_the_controller():
    from swarmtouch.controller.builtin_spec import BUILTIN_ARGS
    from swarmtouch.controller.formation_config import BUILTINS

    assert list(BUILTIN_ARGS) == list(BUILTINS)
    # `swarmtouch --help` registers every command: the controller (numpy, scipy) must load later.
    probe = "import sys, swarmtouch.cli as c; c.build_parser(); print(sorted(m for m in sys.modules if m.startswith(('scipy', 'swarmtouch.controller.'))))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")])}
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "['swarmtouch.controller.builtin_spec']"
