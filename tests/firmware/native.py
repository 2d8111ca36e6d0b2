"""Build the firmware's native doctest binaries and expose every doctest case to pytest.

Each doctest case becomes one pytest test, so the run's closing summary line counts native
firmware tests too. Each case runs in its own process: a sanitizer abort fails only that case.
"""

from __future__ import annotations

import re
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from swarmtouch_sim.build_lock import build_dir_lock

ROOT = Path(__file__).resolve().parents[2]
GLOVE = ROOT / "firmware" / "glove"
BUILD = ROOT / "build"
NATIVE = BUILD / "native"


class NativeBuildError(RuntimeError):
    """The native firmware tests did not build; the message carries the compiler output."""


@dataclass(frozen=True)
class DoctestCase:
    binary: Path
    name: str
    source: str

    @property
    def id(self) -> str:
        return f"{self.binary.name}::{self.name}"


def make(target: str) -> None:
    """Run ``make -C firmware/glove TARGET``; raise with the output if it fails."""
    with build_dir_lock(BUILD, target):  # xdist workers may ask for the same target at once
        result = subprocess.run(
            ["make", "-s", "-j2", "-C", str(GLOVE), target, f"BUILD={BUILD}"],
            capture_output=True, text=True,
        )
    if result.returncode != 0:
        raise NativeBuildError(f"make {target} failed:\n{result.stdout}\n{result.stderr}")


# Doctest cases as the sources declare them: TEST_CASE("name") at the start of a line.
_DECLARED = re.compile(r'^[ \t]*TEST_CASE[ \t]*\([ \t]*"((?:[^"\\\n]|\\.)*)"[ \t]*\)', re.MULTILINE)


def declared_cases() -> list[DoctestCase]:
    """Every doctest case the suites' sources declare, read without building anything.

    Collection uses this, so no xdist worker waits for the sanitizer build (~60 CPU-s cold)
    before it can start other tests; the build runs with the first native test.
    ``test_native_firmware_tests_build_and_exist`` fails if this list and the built binaries'
    ``--list-test-cases`` ever differ, so a case this reader misses cannot go unrun.
    """
    cases: list[DoctestCase] = []
    for suite in sorted(p for p in (GLOVE / "test").glob("test_*") if p.is_dir()):  # the Makefile's TEST_DIRS
        for source in sorted([*suite.glob("*.cpp"), *suite.glob("*.inc"), *suite.glob("*.h")]):
            text = source.read_text(encoding="utf-8")
            for match in _DECLARED.finditer(text):
                line = text.count("\n", 0, match.start()) + 1
                name = match.group(1).encode().decode("unicode_escape")
                cases.append(DoctestCase(NATIVE / suite.name, name, f"{source.relative_to(GLOVE)}:{line}"))
    return cases


def list_cases() -> list[DoctestCase]:
    """Build every native test binary and list its doctest cases."""
    make("native-tests")
    cases: list[DoctestCase] = []
    for binary in sorted(NATIVE.glob("test_*")):
        out = subprocess.run([str(binary), "--list-test-cases", "--reporters=xml"], capture_output=True, text=True, check=True)
        for node in ET.fromstring(out.stdout).iter("TestCase"):
            name = node.get("name", "")
            if any(c in name for c in ",*?\\"):
                raise NativeBuildError(f"doctest case name {name!r} in {binary.name} must not contain , * ? or \\ (they are filter syntax)")
            cases.append(DoctestCase(binary, name, f"{node.get('filename')}:{node.get('line')}"))
    names = [c.id for c in cases]
    duplicates = {n for n in names if names.count(n) > 1}
    if duplicates:
        raise NativeBuildError(f"duplicate doctest case names: {sorted(duplicates)}")
    return cases


def run_case(case: DoctestCase, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """Run one doctest case by exact name."""
    return subprocess.run(
        [str(case.binary), f"--test-case={case.name}", "--no-intro", "--no-version"],
        capture_output=True, text=True, timeout=timeout_s,
    )
