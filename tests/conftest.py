"""Shared pytest configuration for SwarmTouch."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root."""
    return ROOT


@pytest.fixture(scope="session", autouse=True)
def children_get_no_terminal():
    """Processes the tests start read /dev/null, not the developer's terminal.

    ``swarmtouch run`` and ``demo`` put a terminal on stdin into cbreak mode for the flight keys
    (and give it back on exit); a test that SIGKILLs one would leave the developer's terminal in
    that mode. Tests that want a terminal give the process a pty of their own.
    """
    import os

    try:
        saved = os.dup(0)
    except OSError:  # no stdin at all
        yield
        return
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.close(devnull)
    try:
        yield
    finally:
        os.dup2(saved, 0)
        os.close(saved)
