"""Small modules with one job: no hand-written Python file of the host or the simulators is longer
than 500 lines. Generated files (``linguist-generated`` in .gitattributes) are left out."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500


def _generated() -> set[Path]:
    lines = (ROOT / ".gitattributes").read_text(encoding="utf-8").splitlines()
    return {ROOT / line.split()[0] for line in lines if "linguist-generated" in line and not line.startswith("#")}


def test_no_hand_written_module_is_over_500_lines():
    generated = _generated()
    assert ROOT / "host" / "swarmtouch" / "protocol.py" in generated  # the exclusion reads the real file
    long = sorted(
        f"{path.relative_to(ROOT)} ({n} lines)"
        for top in ("host", "sim")
        for path in (ROOT / top).rglob("*.py")
        if path not in generated and (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    )
    assert not long, f"split these into modules with one job each (at most {MAX_LINES} lines): {long}"
