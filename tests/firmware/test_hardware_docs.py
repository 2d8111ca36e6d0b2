"""The glove's hardware docs (firmware/glove/hardware): current, and true to the firmware.

Like ``protocol/generate.py --check``: the schematic, the BOM table and the level table are made
by generate.py, and a stale committed file fails here with the command that fixes it.
"""

from __future__ import annotations

import csv
import importlib.util
import re
import shutil
import subprocess
import sys

import pytest

from tests.firmware.native import GLOVE, ROOT

HARDWARE = GLOVE / "hardware"
GENERATE = HARDWARE / "generate.py"


@pytest.fixture(scope="module")
def generate():
    spec = importlib.util.spec_from_file_location("glove_hardware_generate", GENERATE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _svg_texts() -> list[str]:
    svg = (HARDWARE / "schematic.svg").read_text(encoding="utf-8")
    return [t.strip() for t in re.findall(r">([^<>]+)<", svg) if t.strip()]


def _expand(designators: str) -> list[str]:
    """'Q1-Q5' -> ['Q1', ..., 'Q5']; 'U4-ADP' stays one name."""
    match = re.fullmatch(r"([A-Z]+)(\d+)-\1(\d+)", designators)
    if not match:
        return [designators]
    prefix, first, last = match.group(1), int(match.group(2)), int(match.group(3))
    return [f"{prefix}{n}" for n in range(first, last + 1)]


def test_committed_hardware_docs_are_what_the_code_makes():
    result = subprocess.run([sys.executable, str(GENERATE), "--check"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr


def test_check_names_a_stale_schematic_and_the_fix(generate, tmp_path, monkeypatch):
    for name in ("schematic.svg", "schematic.png", "bom.md", "README.md", "bom.csv"):
        shutil.copy2(HARDWARE / name, tmp_path / name)
    for attr, name in (("SVG", "schematic.svg"), ("PNG", "schematic.png"), ("BOM_MD", "bom.md"),
                       ("README", "README.md"), ("BOM_CSV", "bom.csv")):
        monkeypatch.setattr(generate, attr, tmp_path / name)
    assert generate.stale_files() == []
    svg = tmp_path / "schematic.svg"
    svg.write_text(svg.read_text(encoding="utf-8").replace(">D9<", ">D11<"), encoding="utf-8")
    with (tmp_path / "bom.csv").open("a", encoding="utf-8") as f:
        f.write("R99,1,resistor,1 kOhm,x,THT,0.10,added without regenerating\n")
    assert generate.stale_files() == ["schematic.svg", "bom.md"]
    from PIL import Image

    Image.new("RGB", (8, 8), "white").save(tmp_path / "schematic.png")  # a PNG not rendered from this SVG
    assert generate.stale_files() == ["schematic.svg", "schematic.png", "bom.md"]
    assert generate.main(["--check"]) == 1


def test_schematic_drives_the_firmwares_motor_pins():
    header = (GLOVE / "include" / "swarmtouch_protocol.h").read_text()
    pins = [int(p) for p in re.search(r"MOTOR_PINS\[\d+\] = \{([^}]*)\}", header).group(1).split(",")]
    texts = _svg_texts()
    for pin in pins:
        # the UNO's pin name, its net tag there, and the net tag at the driver's gate resistor
        assert texts.count(f"D{pin}") == 3, f"pin D{pin}: drawn {texts.count(f'D{pin}')} times"
    used = {int(t[1:]) for t in texts if re.fullmatch(r"D\d+", t)}
    assert used == set(pins)
    for uart in ("D0/RX", "D1/TX"):
        assert uart in texts


def test_every_bom_part_is_drawn_and_every_drawn_part_is_in_the_bom():
    with (HARDWARE / "bom.csv").open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    bom = {name for row in rows for name in _expand(row["designator"])}
    for row in rows:
        assert int(row["qty"]) == len(_expand(row["designator"])), row
        assert float(row["unit_cost_usd"]) > 0 and row["manufacturer_part"], row
    # (Diodes are CR: D3, D5 ... are the UNO's pin names.)
    drawn = {token for text in _svg_texts() for token in re.findall(r"\b(?:BT|SW|CR|[UQRCMF])\d+\b", text)}
    # The XBee breakout, the proto shield and the leads are in the BOM but are not circuit symbols.
    assert bom - {"U4-ADP", "PCB1", "W1"} - drawn == set()
    assert drawn - bom == set()


def test_png_is_a_readable_image_of_the_svg(generate):
    from PIL import Image

    png = (HARDWARE / "schematic.png").read_bytes()
    width, height = Image.open(HARDWARE / "schematic.png").size
    assert width > 2000 and height > 1000
    assert generate.png_stamp(png) is not None
