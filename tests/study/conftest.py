"""Fixtures of the study tests: the glove emulator's binary, built once."""

from __future__ import annotations

import pytest

from swarmtouch_sim.glove import emulator_binary


@pytest.fixture(scope="session")
def emulator_path():
    return emulator_binary()
