"""The glove package's modules import alone and form no import cycle (issue 19: the transport
factory once imported its XBee subclass, which imports the factory's module)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

import swarmtouch.links.glove as glove_package
from swarmtouch.links.glove.config import TRANSPORTS
from swarmtouch.links.glove.transports import TRANSPORT_TYPES, transport_class

PACKAGE_DIR = Path(glove_package.__file__).parent
MODULES = sorted(f"swarmtouch.links.glove.{p.stem}" for p in PACKAGE_DIR.glob("*.py") if p.stem != "__init__")


def _imports(path: Path) -> set[str]:
    """Every swarmtouch.links.glove module ``path`` imports, at module level or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        found |= {n for n in names if n in MODULES}
    return found


def test_no_import_cycle_between_the_glove_modules():
    graph = {m: _imports(PACKAGE_DIR / f"{m.rsplit('.', 1)[1]}.py") for m in MODULES}
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> None:
        if module in path:
            pytest.fail("import cycle: " + " -> ".join(path[path.index(module):] + [module]))
        if module in done:
            return
        for imported in sorted(graph[module]):
            visit(imported, path + [module])
        done.add(module)

    for module in MODULES:
        visit(module, [])


def test_each_glove_module_imports_alone_in_a_fresh_interpreter():
    env = {**os.environ, "PYTHONPATH": str(PACKAGE_DIR.parents[2])}  # this tree's host/
    code = "import importlib, sys\nfor name in sys.argv[1:]:\n    importlib.import_module(name)\n"
    # One interpreter each (an order that happens to work must not hide a cycle), all at once.
    processes = {module: subprocess.Popen([sys.executable, "-c", code, module], stdout=subprocess.DEVNULL,
                                          stderr=subprocess.PIPE, text=True, env=env) for module in MODULES}
    try:
        for module, process in processes.items():
            _, stderr = process.communicate(timeout=120)
            assert process.returncode == 0, f"{module}: {stderr[-800:]}"
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.kill()
                process.wait()


def test_every_config_kind_has_a_registered_transport():
    assert set(TRANSPORT_TYPES) == set(TRANSPORTS)
    assert [transport_class(k).__name__ for k in ("serial", "xbee")] == ["SerialTransport", "XBeeTransport"]
    with pytest.raises(TypeError, match="registered: serial, xbee"):
        transport_class("carrier-pigeon")


def test_the_session_core_imports_no_transport_library():
    """The pure core needs neither pyserial nor digi-xbee (only its shell and transports do).

    (A bare ``digi`` namespace module is there at startup, put by digi-xbee's .pth file.)"""
    env = {**os.environ, "PYTHONPATH": str(PACKAGE_DIR.parents[2])}
    code = ("import sys, swarmtouch.links.glove.session\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('serial', 'swarmtouch_sim') or m.startswith('digi.')))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert result.returncode == 0, result.stderr[-800:]
    assert result.stdout.strip() == "[]"
