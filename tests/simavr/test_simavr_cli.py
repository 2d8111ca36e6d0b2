"""``swarmtouch sim glove-avr``: the by-hand way to watch the real firmware play a pattern."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from tests.simavr.timing import EDGE_TOLERANCE_MS

ROOT = Path(__file__).resolve().parents[2]


def test_glove_avr_command_plays_a_pattern_and_reports_its_edges(artifacts):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")])}
    result = subprocess.run([sys.executable, "-m", "swarmtouch", "sim", "glove-avr", "--play", "CC"],
                            capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "CC (contracted, constant)" in result.stdout
    assert len(re.findall(r"-> duty", result.stdout)) == 10  # 5 fingers on and off once
    worst = float(re.search(r"worst edge error ([\d.]+) ms", result.stdout).group(1))
    assert worst <= EDGE_TOLERANCE_MS
