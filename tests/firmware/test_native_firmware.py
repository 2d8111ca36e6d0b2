"""Every native doctest case of the glove firmware (g++ with address/undefined sanitizers)."""

from __future__ import annotations

import re

import pytest

from tests.firmware.native import DoctestCase, NativeBuildError, list_cases, run_case

# A build failure must fail one test, not abort the whole session at collection.
try:
    CASES = list_cases()
    BUILD_ERROR = None
except NativeBuildError as exc:
    CASES, BUILD_ERROR = [], str(exc)


def test_native_firmware_tests_build_and_exist():
    assert BUILD_ERROR is None, BUILD_ERROR
    assert len(CASES) > 0, "no doctest cases were found in build/native/test_*"


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_native(case: DoctestCase):
    result = run_case(case)
    assert result.returncode == 0, f"{case.source}\n{result.stdout}\n{result.stderr}"
    ran_once = re.search(r"test cases:\s+1 \|\s+1 passed \|\s+0 failed", result.stdout)
    assert ran_once, f"the case did not run and pass exactly once:\n{result.stdout}"
