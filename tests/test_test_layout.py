"""The test tree itself: pytest imports test modules by path (``--import-mode=importlib``), so
test helpers are imported one way, as modules of the ``tests`` tree
(``from tests.glove_link.glove_helpers import ...``), never by bare name after a sys.path edit."""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def _helpers() -> set[str]:
    return {p.stem for p in TESTS.rglob("*.py") if not p.name.startswith("test_") and p.name != "conftest.py"}


def _bare_helper_imports(path: Path, helpers: set[str], root: Path = TESTS) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").split(".")[0] in helpers):
            found.append(f"{path.relative_to(root)}:{node.lineno}")
        elif isinstance(node, ast.Import) and any(alias.name.split(".")[0] in helpers for alias in node.names):
            found.append(f"{path.relative_to(root)}:{node.lineno}")
    return found


def test_test_helpers_are_imported_as_modules_of_the_tests_tree():
    helpers = _helpers()
    offenders = [hit for path in sorted(TESTS.rglob("*.py")) for hit in _bare_helper_imports(path, helpers)]
    assert not offenders, f"import these helpers as tests.<dir>.<module> (absolute): {offenders}"


def test_the_check_sees_a_bare_and_a_relative_helper_import(tmp_path):
    probe = tmp_path / "test_probe.py"
    probe.write_text("import glove_helpers\nfrom .support import x\nfrom tests.controller.support import y\n")
    hits = _bare_helper_imports(probe, {"glove_helpers", "support"}, root=tmp_path)
    assert [h.rsplit(":", 1)[1] for h in hits] == ["1", "2"]

