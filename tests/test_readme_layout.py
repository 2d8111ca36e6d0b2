"""The README's layout table is the tree: every package has its row, every row names a real path."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _rows() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## Layout\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\| `([^`]+)` \|", section, flags=re.MULTILINE)


def _packages() -> set[str]:
    """Every package directory under host/swarmtouch and sim/swarmtouch_sim (links/ by its rooms)."""
    found = set()
    for top in (ROOT / "host" / "swarmtouch", ROOT / "sim" / "swarmtouch_sim"):
        for init in top.rglob("__init__.py"):
            package = init.parent
            # one row per room: top-level packages, and links/ by the link packages inside it
            depth = len(package.relative_to(top).parts)
            if depth == 1 and package.name != "links" or depth == 2 and package.parent.name == "links":
                found.add(f"{package.relative_to(ROOT).as_posix()}/")
    return found


def test_every_row_names_a_path_that_exists():
    missing = [row for row in _rows() if not (ROOT / row).exists()]
    assert not missing, f"the README's layout table names paths that are not in the tree: {missing}"


def test_every_package_has_a_row():
    unlisted = sorted(_packages() - set(_rows()))
    assert not unlisted, f"add a row for these packages to the README's ## Layout table: {unlisted}"
