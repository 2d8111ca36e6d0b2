"""The PlatformIO route, offline: our dev-platforms with Debian's toolchains (make pio-test).

CI runs ``firmware/glove/pio-offline/pio_offline.py`` (= ``make pio-test``): ``pio test -e
native_offline -v`` then ``pio run -e uno_offline``. These tests run exactly that, with no
network where the machine allows a network namespace, and check it agrees with the Makefile
route; they flash a fake UNO bootloader through ``-t upload``; then they break a copy of the
project (a failing CHECK, an ASan error, a warning, a blown budget) and watch the step fail.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.firmware.native import GLOVE, ROOT, list_cases, make
from tests.firmware.stk500_fake import FakeBootloader, intel_hex_image

PIO_OFFLINE = GLOVE / "pio-offline" / "pio_offline.py"
TIMEOUT_S = 900  # cold, the CI step takes ~45 s of CPU; far more on a loaded 2-core machine


def _network_namespace_works() -> bool:
    try:
        return subprocess.run(["unshare", "-rn", "true"], capture_output=True, timeout=30).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


OFFLINE_PREFIX = ["unshare", "-rn"] if _network_namespace_works() else []


def run_offline(script: Path, *args: str, home: Path, cwd: Path = ROOT, **env_vars: str) -> subprocess.CompletedProcess:
    """Run pio_offline.py with HOME pointed at an empty directory, without network if possible."""
    env = dict(os.environ, HOME=str(home), **env_vars)
    return subprocess.run(
        [*OFFLINE_PREFIX, sys.executable, str(script), *args],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT_S,
    )


def _budget_line(text: str) -> tuple[int, int]:
    match = re.search(r"glove firmware: flash (\d+) / 16384 bytes, static RAM (\d+) / 1024 bytes", text)
    assert match, f"no budget line in:\n{text[-3000:]}"
    return int(match.group(1)), int(match.group(2))


@pytest.fixture(scope="module")
def ci_step(tmp_path_factory):
    """The CI step itself, run once for this module."""
    home = tmp_path_factory.mktemp("home")
    result = run_offline(PIO_OFFLINE, home=home)
    return result, home


def test_pio_route_runs_every_native_suite_and_builds_the_uno_offline(ci_step):
    result, home = ci_step
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-6000:]
    summary = re.search(r"(\d+) test cases: (\d+) succeeded", output)
    assert summary, output[-3000:]
    # The same doctest cases the Makefile route runs, every one passed under PlatformIO.
    assert int(summary.group(1)) == int(summary.group(2)) == len(list_cases())
    assert re.search(r"uno_offline\s+SUCCESS", output), output[-3000:]
    assert not any(home.iterdir()), f"pio wrote outside the repository: {sorted(p.name for p in home.iterdir())}"
    if not OFFLINE_PREFIX:
        print("note: no network namespace here (unshare -rn), so offline was not enforced")


def test_pio_uno_build_reports_the_makefile_build_size(ci_step):
    result, _ = ci_step
    make("uno")
    makefile = subprocess.run(
        [sys.executable, str(GLOVE / "tools" / "check_size.py"), str(ROOT / "build" / "uno" / "glove.elf")],
        capture_output=True, text=True, check=True,
    )
    assert _budget_line(result.stdout) == _budget_line(makefile.stdout)
    assert (ROOT / "build" / "pio" / "build" / "uno_offline" / "firmware.hex").is_file()


def test_pio_upload_flashes_the_hex_with_debians_avrdude(ci_step, tmp_path):
    """`pio run -e uno_offline -t upload --upload-port PORT` against a fake UNO bootloader on a pty:
    avrdude writes every page and verifies it. Not tested here: USB, the auto-reset, a real chip."""
    hex_file = ROOT / "build" / "pio" / "build" / "uno_offline" / "firmware.hex"
    with FakeBootloader() as uno:
        result = run_offline(PIO_OFFLINE, "run", "-e", "uno_offline", "-t", "upload", "--upload-port", uno.port, "-v", home=tmp_path)
        output = result.stdout + result.stderr
        assert result.returncode == 0, output[-4000:]
        image = intel_hex_image(hex_file.read_text())
        assert image and all(uno.flash[address] == byte for address, byte in image.items())
    assert re.search(rf"avrdude -p atmega328p -c arduino -D -P \"?{re.escape(uno.port)}\"? -b 115200 -U flash:w:", output), output[-3000:]
    assert f"{len(image)} bytes of flash verified" in output
    assert "glove firmware: flash" in output, "the budget check must run before an upload"


def test_uno_compile_lines_carry_cxx11_and_werror_on_our_sources_only(tmp_path):
    """The [env] flag bug: build_unflags stripped the -std of build_flags, and gcc-avr 5.4's own
    default (gnu++98) cannot build the firmware. A fresh verbose build shows every line."""
    env = dict(os.environ, PLATFORMIO_WORKSPACE_DIR=str(tmp_path / "pio"))
    result = subprocess.run(
        [sys.executable, str(PIO_OFFLINE), "run", "-e", "uno_offline", "-v"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT_S,
    )
    assert result.returncode == 0, (result.stdout + result.stderr)[-4000:]
    compiles = [line for line in result.stdout.splitlines() if line.startswith("avr-g++ ") and " -c " in line]
    ours = [line for line in compiles if " firmware/glove/src/" in line]
    core = [line for line in compiles if "/usr/share/arduino/" in line.split()[-1]]
    assert len(ours) == 1 + len(list((GLOVE / "src" / "core").glob("*.cpp")))
    assert core, "the Arduino core was not built"
    for line in ours:
        assert " -std=gnu++11 " in line and " -Werror " in line and " -Wextra " in line, line
    for line in core:
        assert " -std=gnu++11 " in line and " -Werror" not in line and " -w " in line, line


def test_no_env_unflags_a_flag_it_sets():
    from platformio.project.config import ProjectConfig

    config = ProjectConfig(str(ROOT / "platformio.ini"))
    for env in config.envs():
        section = f"env:{env}"
        flags = set(" ".join(config.get(section, "build_flags") + config.get(section, "build_src_flags")).split())
        unflags = set(" ".join(config.get(section, "build_unflags")).split())
        assert not flags & unflags, f"{section} unflags what it sets: {sorted(flags & unflags)}"
        assert "-std=gnu++11" in flags, section


# ---------------------------------------------------------------- the step must fail when it should

# The suite's main() (doctest's implementation, the slow part to compile) is a file of its own,
# the same in both suites, so the second suite takes it from the build cache.
SUITE_MAIN = '#include "../doctest_main.h"\n'

FAILING_CHECK = """#include <doctest.h>
TEST_CASE("injected: one and one make three") { CHECK(1 + 1 == 3); }
"""

# memcpy, so AddressSanitizer (not UBSan's object-size check) is the one to catch it.
HEAP_OVERFLOW = """#include <doctest.h>
#include <string.h>
TEST_CASE("injected: copy past a heap block") {
  volatile size_t bytes = 5 * sizeof(int);  // not a constant, or -Werror stops the build first
  int* block = new int[4]();
  int copy[5];
  memcpy(copy, block, bytes);
  delete[] block;
  CHECK(copy[0] == 0);
}
"""


@pytest.fixture(scope="module")
def broken_copy(tmp_path_factory):
    """A copy of the project whose test tree holds only an injected suite (set by each test)."""
    root = tmp_path_factory.mktemp("project")
    shutil.copy2(ROOT / "platformio.ini", root)
    for part in ("include", "src", "tools", "pio-offline"):
        shutil.copytree(GLOVE / part, root / "firmware" / "glove" / part, ignore=shutil.ignore_patterns("__pycache__"))
    test_dir = root / "firmware" / "glove" / "test"
    shutil.copytree(GLOVE / "test" / "support", test_dir / "support")
    for name in ("doctest_main.h", "test_custom_runner.py"):
        shutil.copy2(GLOVE / "test" / name, test_dir)
    return root


def _run_with_suite(project: Path, source: str, home: Path) -> str:
    suite = project / "firmware" / "glove" / "test" / "test_injected"
    suite.mkdir(exist_ok=True)
    (suite / "main.cpp").write_text(SUITE_MAIN)
    (suite / "test_injected.cpp").write_text(source)
    # The repository's build cache: the core's objects compiled for the CI step are reused.
    result = run_offline(
        project / "firmware" / "glove" / "pio-offline" / "pio_offline.py", home=home, cwd=project,
        PLATFORMIO_BUILD_CACHE_DIR=str(ROOT / "build" / "pio-cache"),
    )
    output = result.stdout + result.stderr
    assert result.returncode != 0, f"the CI step passed with a broken test:\n{output[-4000:]}"
    assert "pio test -e native_offline -v failed" in output, output[-4000:]
    assert "$ pio run -e uno_offline" not in output, "the UNO build must not run after a failed test step"
    return output


def test_a_failing_check_fails_the_ci_step(broken_copy, tmp_path):
    output = _run_with_suite(broken_copy, FAILING_CHECK, tmp_path)
    assert "ERROR: CHECK( 1 + 1 == 3 ) is NOT correct!" in output, output[-4000:]
    assert "test_injected [FAILED]" in output and "1 failed, 0 succeeded" in output, output[-3000:]


def test_an_address_sanitizer_error_fails_the_ci_step(broken_copy, tmp_path):
    output = _run_with_suite(broken_copy, HEAP_OVERFLOW, tmp_path)
    assert "AddressSanitizer: heap-buffer-overflow" in output, output[-4000:]
    assert "ERRORED" in output, output[-3000:]


def test_the_pio_uno_build_fails_beyond_the_budget(broken_copy, tmp_path):
    check_size = broken_copy / "firmware" / "glove" / "tools" / "check_size.py"
    original = check_size.read_text()
    check_size.write_text(original.replace("FLASH_BUDGET_BYTES = 16384", "FLASH_BUDGET_BYTES = 1024"))
    try:
        result = run_offline(broken_copy / "firmware" / "glove" / "pio-offline" / "pio_offline.py",
                             "run", "-e", "uno_offline", home=tmp_path, cwd=broken_copy,
                             PLATFORMIO_BUILD_CACHE_DIR=str(ROOT / "build" / "pio-cache"))
    finally:
        check_size.write_text(original)
    output = result.stdout + result.stderr
    assert result.returncode != 0, output[-3000:]
    assert re.search(r"error: flash \d+ bytes exceeds the budget of 1024", output), output[-3000:]


def test_a_warning_in_our_sources_fails_the_pio_uno_build(broken_copy, tmp_path):
    source = broken_copy / "firmware" / "glove" / "src" / "core" / "injected_warning.cpp"
    source.write_text("int injected_warning() { int unused = 1; return 0; }\n")
    try:
        result = run_offline(broken_copy / "firmware" / "glove" / "pio-offline" / "pio_offline.py",
                             "run", "-e", "uno_offline", home=tmp_path, cwd=broken_copy,
                             PLATFORMIO_BUILD_CACHE_DIR=str(ROOT / "build" / "pio-cache"))
    finally:
        source.unlink()
    output = result.stdout + result.stderr
    assert result.returncode != 0, output[-3000:]
    assert "injected_warning.cpp" in output and "[-Werror=unused-variable]" in output, output[-3000:]
