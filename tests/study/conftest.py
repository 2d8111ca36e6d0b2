"""Fixtures of the study tests: the glove emulator's binary, built once; ``study`` commands on ptys;
short custom patterns (uploaded through the link, as a lab's redesigned patterns would be), so a
session takes seconds."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmtouch.links.glove.patterns import load_custom_patterns
from swarmtouch.study.patterns import study_patterns
from tests.study.pty_driver import PtyCommand
from swarmtouch_sim.glove import emulator_binary

SHORT_PATTERNS = """
[[patterns]]
slot = 0
name = "rise"
steps = [
    { fingers = [3], level = "low", duration_ms = 60, gap_ms = 40 },
    { fingers = [1, 5], level = "high", duration_ms = 60, gap_ms = 40 },
]

[[patterns]]
slot = 1
name = "fall"
steps = [
    { fingers = [1, 5], level = "high", duration_ms = 60, gap_ms = 40 },
    { fingers = [3], level = "low", duration_ms = 60, gap_ms = 40 },
]

[[patterns]]
slot = 2
name = "flat"
steps = [
    { fingers = [2, 4], level = "mid", duration_ms = 80, gap_ms = 40 },
]
"""


@pytest.fixture
def pattern_file(tmp_path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT_PATTERNS)
    return path


@pytest.fixture
def short_patterns(pattern_file):
    return study_patterns(None, load_custom_patterns(pattern_file))


@pytest.fixture(scope="session")
def emulator_path():
    return emulator_binary()


@pytest.fixture
def commands(tmp_path):
    """``commands(*args)`` starts ``swarmtouch ARGS`` on a pty in ``tmp_path``; every one is closed after the test."""
    started: list[PtyCommand] = []

    def start(*args: str) -> PtyCommand:
        command = PtyCommand(*args, stderr_path=tmp_path / f"stderr{len(started)}.txt", cwd=tmp_path)
        started.append(command)
        return command

    yield start
    for command in started:
        command.close()
