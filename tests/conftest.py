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
