"""The real UNO build with Debian's avr-gcc and Arduino core, and its flash/RAM budget."""

from __future__ import annotations

import re
import subprocess
import sys

from tests.firmware.native import BUILD, GLOVE, make

ELF = BUILD / "uno" / "glove.elf"
CHECK_SIZE = GLOVE / "tools" / "check_size.py"


def _check_size(flash_budget: int, ram_budget: int) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(CHECK_SIZE), str(ELF), "--flash-budget", str(flash_budget), "--ram-budget", str(ram_budget)],
        capture_output=True, text=True,
    )


def test_uno_firmware_builds_and_fits_half_the_chip():
    make("uno")  # fails (and so does this test) when over 16 KB flash or 1 KB static RAM
    assert ELF.exists() and (BUILD / "uno" / "glove.hex").exists()
    result = _check_size(16384, 1024)
    assert result.returncode == 0
    flash, ram = map(int, re.search(r"flash (\d+) / \d+ bytes, static RAM (\d+)", result.stdout).groups())
    assert 2000 < flash <= 16384
    assert 100 < ram <= 1024


def test_budget_check_fails_loudly_when_the_firmware_outgrows_it():
    make("uno")
    result = _check_size(1024, 64)
    assert result.returncode == 1
    assert "flash" in result.stderr and "exceeds the budget of 1024" in result.stderr
    assert "static RAM" in result.stderr and "exceeds the budget of 64" in result.stderr


def test_builtin_pattern_table_lives_in_flash_not_ram():
    from swarmtouch import protocol

    make("uno")
    symbols = subprocess.run(["avr-nm", "-C", "-S", str(ELF)], capture_output=True, text=True, check=True).stdout
    line = next(line for line in symbols.splitlines() if line.endswith("swarmtouch::proto::BUILTIN_STEPS"))
    address, size = (int(field, 16) for field in line.split()[:2])
    steps = sum(len(p.steps) for p in protocol.BUILTIN_PATTERNS.values())
    assert size == steps * (protocol.MOTOR_COUNT + 4)
    assert address < 0x800000, "PROGMEM data must be in flash; 0x800000+ is RAM on the AVR"
