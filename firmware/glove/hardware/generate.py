#!/usr/bin/env python3
"""The glove's hardware docs from code: ``make hardware`` writes them, ``--check`` finds stale ones.

- schematic.svg / schematic.png, drawn with schemdraw. The motor pins come from the generated
  protocol module (the spec's ``[[fingers]]``), the table the firmware's ``proto::MOTOR_PINS`` is
  generated from, so the drawing cannot drift from the firmware.
- bom.md, the Markdown table of bom.csv (the BOM's source), with the total.
- the drive-level table in README.md (between its ``levels`` markers), from the spec's duties.

    generate.py            write them
    generate.py --check    fail when a committed file is not what this code makes
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(ROOT / "host"))

import schemdraw  # noqa: E402
import schemdraw.elements as elm  # noqa: E402

from swarmtouch.protocol import FINGERS, LEVELS, UART_BAUD  # noqa: E402

SVG = HERE / "schematic.svg"
PNG = HERE / "schematic.png"
BOM_CSV = HERE / "bom.csv"
BOM_MD = HERE / "bom.md"
README = HERE / "README.md"
LEVELS_BEGIN, LEVELS_END = "<!-- levels:begin (generate.py) -->", "<!-- levels:end -->"
# The motor rail (U3) and the motors' rated operating point, as in README.md's power budget.
VMOT_V = 3.3
MOTOR_RATED_V = 3.0
MOTOR_RATED_MA = (60, 100)
# The PNG carries the SHA-256 of the SVG it was rendered with: rasterisers differ between
# machines, so the check compares the SVG byte for byte and the PNG by that stamp.
PNG_STAMP_KEY = "Source-SVG-SHA256"
CHANNEL_DX = 10.0


def _buck(d: schemdraw.Drawing, regulator: str, capacitor: str, rail: str) -> None:
    """A step-down module from the current point, its bulk capacitor, and the rail it makes."""
    d += elm.Line().right(2)
    d += (reg := elm.VoltageRegulator().right().anchor("in").label(regulator, loc="top", ofst=0.5))
    d += elm.Ground().at(reg.gnd)
    d += elm.Line().right(1.5).at(reg.out)
    d += (node := elm.Dot())
    d += elm.Capacitor(polar=True).down().at(node.center).label(capacitor, loc="bottom", ofst=0.3)
    d += elm.Ground()
    d += elm.Line().right(2).at(node.center)
    d += elm.Vdd().label(rail)


def _power(d: schemdraw.Drawing) -> None:
    """2S LiPo -> switch -> fuse -> two buck regulators: +5V logic rail and VMOT motor rail."""
    d += elm.Label().at((0, 13)).label("POWER INPUT", fontsize=14, halign="left")
    d += (bat := elm.BatteryDouble().up().at((1, 2)).label("BT1\n2S LiPo\n7.4 V", loc="bottom", ofst=0.5))
    d += elm.Ground().at(bat.start)
    d += elm.Switch().up().at(bat.end).label("SW1", loc="bottom", ofst=0.4)
    d += elm.FuseUS().right().label("F1\n1.5 A PTC", ofst=0.3)
    d += (vbat := elm.Dot().label("VBAT", loc="top"))
    _buck(d, "U2 5 V buck\nD36V28F5", "C1\n47 µF", "+5V")
    d += elm.Line().down(6).at(vbat.center)
    _buck(d, "U3 3.3 V buck\nD36V28F3", "C2\n220 µF", "VMOT (3.3 V)")


def _uno_and_xbee(d: schemdraw.Drawing) -> None:
    """The UNO fed at its 5V pin; the XBee on its own 3.3 V LDO with a divider on DIN."""
    d += elm.Label().at((0, -5)).label("CONTROLLER AND RADIO", fontsize=14, halign="left")
    # Ic pins are listed bottom to top on each side.
    xbee_pins = [
        elm.IcPin(name="DIN", pin="3", anchorname="DIN", side="right"),
        elm.IcPin(name="DOUT", pin="2", anchorname="DOUT", side="right"),
        elm.IcPin(name="VCC", pin="1", anchorname="VCC", side="top"),
        elm.IcPin(name="GND", pin="10", anchorname="GND", side="bottom"),
    ]
    d += (xbee := elm.Ic(size=(6, 5), pins=xbee_pins, pinspacing=1.5)
          .anchor("DOUT").at((7, -15)).label("U4\nXBee-PRO S2B\non adapter", loc="center", fontsize=11))
    left_pins = [
        elm.IcPin(name="5V", anchorname="V5", side="left"),
        elm.IcPin(name="GND", anchorname="GND", side="left"),
        elm.IcPin(name="D1/TX", anchorname="TX", side="left"),
        elm.IcPin(name="D0/RX", anchorname="RX", side="left"),
    ]
    right_pins = [elm.IcPin(name=f"D{f.pin}", anchorname=f"D{f.pin}", side="right") for f in FINGERS]
    d += (uno := elm.Ic(size=(8, 9), pins=left_pins + right_pins, pinspacing=1.5)
          .anchor("RX").at((16, -15)).label("U1\nArduino UNO R3\n(ATmega328P)", loc="center", fontsize=12))
    for finger in FINGERS:
        d += elm.Line().right(1.5).at(getattr(uno, f"D{finger.pin}"))
        d += elm.Tag().right().label(f"D{finger.pin}", fontsize=11)
    d += elm.Line().left(1.5).at(uno.V5)
    d += elm.Tag().left().label("+5V", fontsize=11)
    d += elm.Line().left(1.5).at(uno.GND)
    d += elm.Ground()
    # DOUT (3.3 V) -> RX directly: 3.3 V is above the ATmega's VIH (0.6 VCC = 3.0 V).
    d += elm.Line().at(xbee.DOUT).to(uno.RX)
    # TX (5 V) -> DIN through a 1k/2k divider: 5 V x 2/3 = 3.3 V, within the XBee's input range.
    d += (r1 := elm.Resistor().left().at(uno.TX).length(4).label("R1\n1 kΩ", loc="bottom", ofst=0.2, fontsize=10))
    d += (junction := elm.Dot())
    d += elm.Line().to(xbee.DIN)
    d += elm.Resistor().down().at(junction.center).length(3).label("R2\n2 kΩ", loc="bottom", fontsize=10)
    d += elm.Ground()
    d += elm.Ground().at(xbee.GND)
    # 3.3 V for the XBee from +5V: the UNO's own 3.3 V pin gives 150 mA; a PRO transmits at ~205 mA.
    d += elm.Line().up(3).at(xbee.VCC)
    d += (vcc := elm.Dot())
    d += (ldo := elm.VoltageRegulator().right().anchor("out").at(vcc.center).label("U5 3.3 V LDO\nAP2112K-3.3", loc="top", ofst=0.5))
    d += elm.Line().left(1).at(ldo.absanchors["in"])
    d += elm.Tag().left().label("+5V", fontsize=11)
    d += elm.Ground().at(ldo.gnd)
    d += elm.Line().right(2).at(vcc.center)
    d += (c3 := elm.Dot())
    d += elm.Capacitor().down().length(2.2).label("C3\n10 µF", loc="bottom", fontsize=10)
    d += elm.Ground()
    d += elm.Line().right(2.2).at(c3.center)
    d += elm.Capacitor().down().length(2.2).label("C4\n100 nF", loc="bottom", fontsize=10)
    d += elm.Ground()
    d += elm.Label().at((0, -24)).label(
        f"UART {UART_BAUD} baud 8N1 (XBee AP=0, BD=6). Unplug the XBee while flashing: it shares D0/D1.",
        fontsize=11, halign="left")


def _motor_channels(d: schemdraw.Drawing) -> None:
    """One low-side N-MOSFET per ERM: gate resistor, pull-down, flyback diode, snubber capacitor."""
    x0, top = 36.0, 10.0
    d += elm.Label().at((x0 - 6, 13)).label(
        "ERM DRIVERS: one per finger, pins from the protocol spec ([[fingers]])", fontsize=14, halign="left")
    for i, finger in enumerate(FINGERS):
        n = i + 1
        x = x0 + i * CHANNEL_DX
        d += elm.Vdd().at((x, top)).label("VMOT")
        d += (motor := elm.Motor().down().at((x, top)).length(3.5).label(f"M{n}\nERM", loc="top", ofst=0.3))
        d += elm.Line().right(1.8).at(motor.start)
        d += (diode := elm.Schottky().down().reverse().length(3.5).label(f"CR{n}\n1N5819", loc="bottom", ofst=0.2, fontsize=10))
        d += elm.Line().left(1.8).at(diode.end)
        d += elm.Line().right(2.4).at(diode.start)
        d += (snub := elm.Capacitor().down().length(3.5).label(f"C{4 + n}\n100 nF", loc="bottom", fontsize=10))
        d += elm.Line().left(2.4).at(snub.end)
        d += elm.Dot().at(motor.end)
        d += elm.Dot().at(diode.start)
        d += (fet := elm.NMos().right().anchor("drain").at(motor.end).label(f"Q{n}\nAO3400A", loc="right", ofst=(0.3, 0.4), fontsize=10))
        d += elm.Ground().at(fet.source)
        d += elm.Line().left(0.6).at(fet.gate)
        d += (gate := elm.Dot())
        d += elm.Resistor().left().length(2.8).label(f"R{2 + n}\n100 Ω", loc="top", fontsize=10)
        d += elm.Tag().left().label(f"D{finger.pin}", fontsize=11)
        d += elm.Resistor().down().at(gate.center).length(2.8).label(f"R{7 + n}\n100 kΩ", loc="bottom", fontsize=10)
        d += elm.Ground()
        d += elm.Label().at((x - 2.5, top - 9.5)).label(f"finger {finger.number}: {finger.name}", fontsize=12, halign="left")
    d += elm.Label().at((x0 - 6, -3)).label(
        "Gate pull-downs keep every motor off while the ATmega's pins float (reset, bootloader, brown-out).\n"
        "VMOT is a rail of its own: ERM start currents never sag the logic supply.\n"
        "Flyback diode across each motor (cathode to VMOT); 100 nF across each motor against brush noise.",
        fontsize=11, halign="left")


def drawing() -> schemdraw.Drawing:
    d = schemdraw.Drawing(show=False)
    d.config(fontsize=11, lw=1.2)
    _power(d)
    _uno_and_xbee(d)
    _motor_channels(d)
    return d


def render() -> tuple[bytes, bytes]:
    """(SVG bytes, PNG bytes) of the schematic."""
    import schemdraw.backends.svg as svg_backend

    # With ziamath installed schemdraw measures text with it, else by a character-width table;
    # always use the table, so the SVG is the same on every machine.
    svg_backend.ziamath = None
    schemdraw.use("svg")
    svg = drawing().get_imagedata("svg")
    svg = svg if isinstance(svg, bytes) else svg.encode()
    schemdraw.use("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    figure = drawing().draw(show=False).getfig()  # getfig() sizes the figure to the drawing
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=80, bbox_inches="tight", facecolor="white",
                    metadata={PNG_STAMP_KEY: hashlib.sha256(svg).hexdigest(), "Software": None})
    return svg, buffer.getvalue()


def png_stamp(png: bytes) -> str | None:
    """The SVG hash stored in a PNG written by render()."""
    from PIL import Image

    return Image.open(io.BytesIO(png)).text.get(PNG_STAMP_KEY)


def bom_markdown() -> str:
    """bom.md: the table of bom.csv with quantities, part numbers and the approximate total."""
    with BOM_CSV.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    total = sum(int(r["qty"]) * float(r["unit_cost_usd"] or 0) for r in rows)
    lines = [
        "# Glove bill of materials",
        "",
        "Generated from bom.csv by generate.py (`make hardware`); edit the CSV, not this file.",
        "Costs are approximate single-quantity list prices in USD; designators match schematic.svg.",
        "",
        "| designator | qty | part | value | manufacturer part | package | unit USD | note |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = [r["designator"], r["qty"], r["part"], r["value"], r["manufacturer_part"], r["package"],
                 r["unit_cost_usd"], r["note"]]
        lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    lines += ["", f"Approximate total for one glove: **{total:.0f} USD** "
              "(plus a second XBee and a USB adapter for the host, and a 2S balance charger).", ""]
    return "\n".join(lines)


def levels_markdown() -> str:
    """The drive-level table: each level's default duty, as motor voltage and current on VMOT."""
    lo, hi = MOTOR_RATED_MA
    lines = [
        LEVELS_BEGIN,
        f"| level | paper's frequency | default duty | share of VMOT | mean motor voltage at {VMOT_V} V | "
        f"current per motor (from {lo}-{hi} mA at {MOTOR_RATED_V:g} V) |",
        "|---|---|---|---|---|---|",
    ]
    for level in LEVELS[1:]:
        share = level.default_duty / 255
        volts = share * VMOT_V
        scale = volts / MOTOR_RATED_V
        lines.append(f"| {level.name} | {level.frequency_hz} Hz | {level.default_duty} | {share:.0%} | {volts:.2f} V | "
                     f"{lo * scale:.0f}-{hi * scale:.0f} mA |")
    full = VMOT_V / MOTOR_RATED_V
    lines += [f"| full duty (start kick) | - | 255 | 100% | {VMOT_V:.2f} V | {lo * full:.0f}-{hi * full:.0f} mA |", LEVELS_END]
    return "\n".join(lines)


def readme_with_levels(text: str) -> str:
    head, rest = text.split(LEVELS_BEGIN, 1)
    _, tail = rest.split(LEVELS_END, 1)
    return head + levels_markdown() + tail


def stale_files() -> list[str]:
    """The committed files that differ from what this code makes."""
    svg, png = render()
    stale = []
    if not SVG.is_file() or SVG.read_bytes() != svg:
        stale.append(SVG.name)
    if not PNG.is_file() or png_stamp(PNG.read_bytes()) != hashlib.sha256(svg).hexdigest():
        stale.append(PNG.name)
    if not BOM_MD.is_file() or BOM_MD.read_text(encoding="utf-8") != bom_markdown():
        stale.append(BOM_MD.name)
    readme = README.read_text(encoding="utf-8")
    if readme != readme_with_levels(readme):
        stale.append(f"{README.name} (levels table)")
    return stale


def write_all() -> list[Path]:
    svg, png = render()
    SVG.write_bytes(svg)
    PNG.write_bytes(png)
    BOM_MD.write_text(bom_markdown(), encoding="utf-8")
    README.write_text(readme_with_levels(README.read_text(encoding="utf-8")), encoding="utf-8")
    return [SVG, PNG, BOM_MD, README]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="fail when a committed file is stale")
    args = parser.parse_args(argv)
    if args.check:
        stale = stale_files()
        if stale:
            print(f"error: {', '.join(stale)} out of date: run `make hardware` and commit the result", file=sys.stderr)
            return 1
        return 0
    written = write_all()
    print(f"wrote {', '.join(str(p.relative_to(ROOT)) for p in written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
