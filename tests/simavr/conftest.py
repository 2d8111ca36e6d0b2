"""Fixtures for the simavr tests: the firmware ELF and harness are built here, from source.

A build failure fails every test with make's output (these tests are never skipped).
"""

from __future__ import annotations

import pytest

from swarmtouch_sim import simavr_glove
from swarmtouch_sim.glove_scenarios import builtin_patterns_in_sequence


@pytest.fixture(scope="session")
def artifacts() -> simavr_glove.Artifacts:
    """The UNO firmware ELF and the simavr harness, built with make."""
    try:
        return simavr_glove.build()
    except simavr_glove.SimavrBuildError as exc:
        pytest.fail(str(exc), pytrace=False)


@pytest.fixture(scope="session")
def pattern_session(artifacts):
    """One simulation that plays all six built-in patterns in sequence (about 16 s of AVR time)."""
    scenario = builtin_patterns_in_sequence()
    return scenario, simavr_glove.run_glove(scenario.script, scenario.duration_ms, artifacts=artifacts)
