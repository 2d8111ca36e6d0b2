"""Every native doctest case of the glove firmware (g++ with address/undefined sanitizers)."""

from __future__ import annotations

import re

import pytest

from tests.firmware.native import DoctestCase, NativeBuildError, declared_cases, list_cases, run_case

# Collected from the sources, so collection builds nothing; the binaries are built (once per
# worker that runs these, under build/'s make lock) by the first test that needs them.
CASES = declared_cases()


@pytest.fixture(scope="session")
def built_cases() -> list[DoctestCase]:
    """The cases the built binaries list; a build failure fails each test that needs them."""
    try:
        return list_cases()
    except NativeBuildError as exc:
        pytest.fail(str(exc), pytrace=False)


def test_native_firmware_tests_build_and_exist(built_cases):
    assert len(built_cases) > 0, "no doctest cases were found in build/native/test_*"
    built = {c.id for c in built_cases}
    declared = {c.id for c in CASES}
    assert built == declared, (f"built but not collected (write them as TEST_CASE(\"name\") on a line of "
                               f"their own): {sorted(built - declared)}; collected but not built: "
                               f"{sorted(declared - built)}")


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_native(case: DoctestCase, built_cases):
    result = run_case(case)
    assert result.returncode == 0, f"{case.source}\n{result.stdout}\n{result.stderr}"
    ran_once = re.search(r"test cases:\s+1 \|\s+1 passed \|\s+0 failed", result.stdout)
    assert ran_once, f"the case did not run and pass exactly once:\n{result.stdout}"
