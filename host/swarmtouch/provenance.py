"""Where a result came from: SwarmTouch's version and git commit, Python and every installed
package, and the firmware of each drone and of the glove.

Used by the run directory's ``versions.json`` and the study's ``plan.json``, so that a figure or
a statistic can be traced to the exact code and hardware that produced it. Nothing here may
fail a run: what cannot be found is recorded as unknown, with the reason.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Mapping

_SOURCE = Path(__file__).resolve().parent
_GIT_TIMEOUT_S = 5.0


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(_SOURCE), *args], capture_output=True, text=True,
                              timeout=_GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def git_info() -> dict[str, Any]:
    """The commit SwarmTouch's source is at, and whether tracked files differ from it.

    Returns ``{"git_commit": sha or None, "git_dirty": bool or None}``; None when the package
    is not a git checkout (an installed wheel) or git is missing. Untracked files do not count
    as dirty (run directories and study data live beside the code).
    """
    commit = _git("rev-parse", "HEAD")
    if commit is None:
        return {"git_commit": None, "git_dirty": None}
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {"git_commit": commit, "git_dirty": None if status is None else bool(status)}


@lru_cache(maxsize=1)
def installed_packages() -> dict[str, str]:
    """Every installed distribution's version (what ``pip freeze`` lists), sorted by name."""
    found: dict[str, str] = {}
    for dist in metadata.distributions():
        name = dist.metadata.get("Name")
        if name:
            found.setdefault(name.lower(), dist.version)
    return dict(sorted(found.items()))


def swarmtouch_version() -> str:
    try:
        return metadata.version("swarmtouch")
    except metadata.PackageNotFoundError:
        return "not installed (source tree)"


def software() -> dict[str, Any]:
    """SwarmTouch's version and commit, Python and the platform (no package list; see :func:`software_versions`)."""
    return {"swarmtouch": swarmtouch_version(), **git_info(), "python": platform.python_version(),
            "python_implementation": platform.python_implementation(), "platform": platform.platform()}


def software_versions() -> dict[str, Any]:
    """:func:`software` plus every installed package's version."""
    return {**software(), "packages": installed_packages()}


# ---------------------------------------------------------------------------------- hardware


def glove_identity(identity: Any) -> dict[str, Any]:
    """The glove's firmware version and protocol from its Identity frame."""
    return {"firmware": f"{identity.fw_major}.{identity.fw_minor}.{identity.fw_patch}",
            "schema_hash": f"0x{identity.schema_hash:08X}", "protocol_version": int(identity.protocol_version)}


def glove_calibration(calibration: Any) -> dict[str, Any]:
    """The glove's PWM duty per motor (thumb first) and level, start kick and where they came from."""
    from swarmtouch.protocol import CalibrationSource, LEVELS

    duty = list(calibration.duty)
    names = [level.name for level in LEVELS if level.value > 0]  # motor-major: low, mid, high per motor
    per_motor = [dict(zip(names, duty[m * len(names):(m + 1) * len(names)])) for m in range(len(duty) // len(names))]
    try:
        source = CalibrationSource(calibration.source).name.lower()
    except ValueError:
        source = f"unknown ({calibration.source})"
    return {"duty_by_motor": per_motor, "kick_ms": int(calibration.kick_ms), "source": source}


def drone_firmware(uri: str, cf: Any) -> dict[str, Any]:
    """One Crazyflie's firmware, read from the parameters cflib fetched at connect (never blocks).

    ``firmware.revision0`` and ``revision1`` are the first 6 bytes of the firmware's git commit,
    ``firmware.modified`` its dirty flag (what cfclient shows); the CRTP protocol version comes
    from the platform service.
    """
    out: dict[str, Any] = {"uri": uri}
    try:
        values = getattr(getattr(cf, "param", None), "values", {}) or {}
        firmware = values.get("firmware", {})
        if "revision0" in firmware:
            rev0 = int(firmware["revision0"])
            rev1 = int(firmware.get("revision1", 0))
            out["firmware_revision"] = f"{rev0:08x}{rev1:04x}"
            out["firmware_modified"] = bool(int(firmware.get("modified", 0)))
        else:
            out["firmware_revision"] = None
            out["note"] = "the drone has no firmware.revision0 parameter"
        protocol = cf.platform.get_protocol_version() if hasattr(cf, "platform") else None
        out["protocol_version"] = None if protocol is None or protocol < 0 else int(protocol)
    except Exception as exc:  # provenance must never stop a run
        out["error"] = f"{type(exc).__name__}: {exc}"
    return out


def swarm_firmware(swarm: Any) -> list[dict[str, Any]]:
    """:func:`drone_firmware` of every connected drone of a swarm link (``[]`` for links without drones)."""
    reported = getattr(swarm, "firmware", None)  # link hosts read it where the cflib objects live
    if isinstance(reported, list):
        return list(reported)
    drones: Iterable = getattr(swarm, "drones", None) or []
    return [drone_firmware(getattr(d, "uri", "?"), getattr(d, "cf", None)) for d in drones]


def add_to_json(path: Path, extra: Mapping[str, Any]) -> None:
    """Merge ``extra`` into the JSON object in ``path`` (written whole, then renamed: never half a file)."""
    data = json.loads(path.read_text()) if path.exists() else {}
    data.update(extra)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)
