"""The arrows between the packages run one way: only ``swarmtouch/commands/`` (the CLI's wiring)
may import the simulator package, so the host never depends on its own test doubles."""

from __future__ import annotations

import ast
from pathlib import Path

HOST = Path(__file__).resolve().parents[1] / "host" / "swarmtouch"


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_only_commands_import_the_simulator_package():
    offenders = sorted(
        str(path.relative_to(HOST.parent))
        for path in HOST.rglob("*.py")
        if "commands" not in path.relative_to(HOST).parts[:1]
        and any(name == "swarmtouch_sim" or name.startswith("swarmtouch_sim.") for name in _imported_modules(path))
    )
    assert not offenders, f"move the simulator wiring into swarmtouch/commands/ or sim/: {offenders}"


def test_the_check_sees_an_import_inside_a_function(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from swarmtouch_sim.world import World\n", encoding="utf-8")
    assert "swarmtouch_sim.world" in _imported_modules(probe)
