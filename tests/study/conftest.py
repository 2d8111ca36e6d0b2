"""Fixtures of the study tests: the glove emulator's binary, built once; ``study`` commands on ptys."""

from __future__ import annotations

import pytest

from tests.study.pty_driver import PtyCommand
from swarmtouch_sim.glove import emulator_binary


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
