"""The test tree itself: pytest imports test modules by basename (rootdir-relative 'prepend'
mode, so sibling helpers import plainly), so two test files with one name would collide."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def test_every_test_module_has_a_unique_basename():
    names = Counter(p.name for p in TESTS.rglob("*.py") if p.name not in ("__init__.py", "conftest.py"))
    clashes = sorted(name for name, count in names.items() if count > 1)
    assert not clashes, f"rename these test modules so each basename is unique: {clashes}"
