"""Build the native glove emulator with make (only what changed is rebuilt)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from swarmtouch_sim.build_lock import build_dir_lock

ROOT = Path(__file__).resolve().parents[3]
EMULATOR_SOURCES = ROOT / "sim" / "glove_emulator"
DEFAULT_BUILD = ROOT / "build"
BINARY_ENV = "SWARMTOUCH_GLOVE_EMULATOR"
"""Environment variable naming a prebuilt emulator, which is then used as is."""


class EmulatorBuildError(RuntimeError):
    """The emulator did not build; the message carries the compiler's output."""


def emulator_binary(build_dir: Path | None = None) -> Path:
    """Path of the glove emulator, built first if its sources (or the firmware's) changed.

    Raises
    ------
    EmulatorBuildError
        With make's output, or a hint when the sources are not there (an installed package).
    """
    override = os.environ.get(BINARY_ENV)
    if override:
        return Path(override)
    build_dir = build_dir or DEFAULT_BUILD
    if not (EMULATOR_SOURCES / "Makefile").exists():
        raise EmulatorBuildError(f"the glove emulator's sources are not at {EMULATOR_SOURCES}: run from a source "
                                 f"checkout, or set {BINARY_ENV} to a built emulator")
    with build_dir_lock(build_dir, "glove_emulator"):
        result = subprocess.run(["make", "-s", "-C", str(EMULATOR_SOURCES), f"BUILD={build_dir}"],
                                capture_output=True, text=True)
    if result.returncode != 0:
        raise EmulatorBuildError(f"building the glove emulator failed (needs g++ and make: `make setup`):\n"
                                 f"{result.stdout}\n{result.stderr}")
    return build_dir / "sim" / "glove_emulator"
