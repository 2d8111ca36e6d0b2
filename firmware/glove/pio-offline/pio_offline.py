#!/usr/bin/env python3
"""PlatformIO offline: ``pio`` with our dev-platforms, Debian's toolchains and a local core dir.

    pio_offline.py                 what ``make pio-test`` and CI run: the native doctest suites
                                   (``pio test -e native_offline -v``) and the UNO build
                                   (``pio run -e uno_offline``, with the flash/RAM budget)
    pio_offline.py ARGS...         ``pio ARGS...`` in the same setting, e.g.
                                   ``run -e uno_offline -t upload --upload-port /dev/ttyACM0``

PlatformIO needs SCons as its core package ``tool-scons``, which it downloads from its registry.
Here a stand-in is made from the PyPI ``scons`` pinned next to ``platformio`` in pyproject.toml
and put into a project-local PLATFORMIO_CORE_DIR (build/pio-core), with the build itself in
build/pio: nothing is written outside the repository, nothing is downloaded. Run it with the
Python that has platformio and scons installed (``make pio-test`` uses .venv).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
CORE_DIR = ROOT / "build" / "pio-core"
WORKSPACE_DIR = ROOT / "build" / "pio"
CI_COMMANDS = (
    ["test", "-e", "native_offline", "-v"],
    ["run", "-e", "uno_offline"],
)


class SetupError(RuntimeError):
    """The offline route cannot run here; the message says what to install."""


def scons_package_version(scons_version: str) -> str:
    """PlatformIO's version of its ``tool-scons`` package for a SCons release.

    PlatformIO packs SCons X.Y.Z as X.XYYZZ.0 (4.11.1 -> 4.41101.0, 4.8.1 -> 4.40801.0).
    """
    major, minor, patch = (int(part) for part in scons_version.split(".")[:3])
    return f"{major}.{major}{minor:02d}{patch:02d}.0"


def install_scons_standin(core_dir: Path = CORE_DIR) -> Path:
    """Make ``tool-scons`` in CORE_DIR from the installed PyPI scons; return its directory."""
    try:
        import SCons
        import semantic_version
        from platformio.dependencies import get_core_dependencies
    except ImportError as exc:
        raise SetupError(
            f"{exc.name} is missing: install the pinned platformio and scons "
            "(pip install -e '.[flash]', or make setup)"
        ) from exc
    version = scons_package_version(SCons.__version__)
    wanted = get_core_dependencies()["tool-scons"]
    if semantic_version.Version(version) not in semantic_version.SimpleSpec(wanted):
        raise SetupError(
            f"this platformio wants tool-scons {wanted}, but the installed scons is {SCons.__version__} "
            f"(= {version}): install the versions pinned together in pyproject.toml (pip install -e '.[flash]')"
        )
    pkg = core_dir / "packages" / "tool-scons"
    meta = pkg / ".piopm"
    if meta.is_file() and json.loads(meta.read_text())["version"] == version:
        return pkg
    shutil.rmtree(pkg, ignore_errors=True)
    shutil.copytree(Path(SCons.__file__).parent, pkg / "SCons", ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "scons.py").write_text(
        "# tool-scons stand-in: the PyPI scons copied next to this file (pio_offline.py)\n"
        "import os, sys\n"
        "sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))\n"
        "import SCons.Script\n"
        "SCons.Script.main()\n"
    )
    (pkg / "package.json").write_text(json.dumps(
        {"name": "tool-scons", "version": version, "description": f"SCons {SCons.__version__} from PyPI (offline stand-in)"}
    ))
    # PlatformIO finds its core packages by owner "platformio" in this file.
    meta.write_text(json.dumps({
        "type": "tool", "name": "tool-scons", "version": version,
        "spec": {"owner": "platformio", "id": None, "name": "tool-scons", "requirements": wanted, "uri": None},
    }))
    return pkg


def pio_environment(core_dir: Path = CORE_DIR, workspace_dir: Path = WORKSPACE_DIR) -> dict[str, str]:
    """Process environment for an offline, project-local ``pio``."""
    env = dict(os.environ)
    # A workspace given by the caller wins (tests build into a temporary one).
    env.setdefault("PLATFORMIO_WORKSPACE_DIR", str(workspace_dir))
    env.setdefault("PLATFORMIO_BUILD_CACHE_DIR", str(workspace_dir.parent / "pio-cache"))
    env.update(
        PLATFORMIO_CORE_DIR=str(core_dir),
        PLATFORMIO_SETTING_ENABLE_TELEMETRY="no",
        PLATFORMIO_DISABLE_UPGRADE_CHECK="true",
        # PlatformIO loads the custom test runner from firmware/glove/test: keep that tree clean.
        PYTHONDONTWRITEBYTECODE="1",
    )
    return env


def run_pio(args: list[str], project_dir: Path = ROOT, core_dir: Path = CORE_DIR,
            workspace_dir: Path | None = None) -> int:
    """Run ``pio ARGS`` offline in PROJECT_DIR; return its exit code."""
    install_scons_standin(core_dir)
    workspace_dir = workspace_dir or (project_dir / "build" / "pio")
    command = [sys.executable, "-m", "platformio", *args]
    print("$ pio " + " ".join(args), flush=True)
    return subprocess.run(command, cwd=project_dir, env=pio_environment(core_dir, workspace_dir)).returncode


def main(argv: list[str]) -> int:
    try:
        if argv:
            return run_pio(argv)
        for args in CI_COMMANDS:
            code = run_pio(list(args))
            if code != 0:
                print(f"error: pio {' '.join(args)} failed (exit {code})", file=sys.stderr)
                return code
        return 0
    except SetupError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
