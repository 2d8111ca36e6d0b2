"""Fixtures of the runtime's end-to-end tests."""

from __future__ import annotations

import pytest

from tests.runtime.runtime_testkit import NOMINAL_GUIDANCE_S, demo


@pytest.fixture(scope="session")
def nominal_demo(tmp_path_factory):
    """One demo flight with the paper's sweep and the glove, for the tests that only read it
    (each flight costs ~15 s of the suite)."""
    return demo(tmp_path_factory.mktemp("demo"), guidance_s=NOMINAL_GUIDANCE_S)
