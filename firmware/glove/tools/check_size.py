#!/usr/bin/env python3
"""Fail when the glove firmware outgrows its budget (flash and static RAM), printing both.

Reads section sizes with ``avr-size -A``: flash = .text + .data, static RAM = .data + .bss.
Both build routes run it: firmware/glove/Makefile (``make uno``) and PlatformIO
(tools/pio_size_budget.py, after ``checkprogsize``), so the budget lives here, once.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys

# Half the ATmega328P (32 KB flash, 2 KB RAM), so there is room to grow.
FLASH_BUDGET_BYTES = 16384
RAM_BUDGET_BYTES = 1024


def sections(elf: str) -> dict[str, int]:
    out = subprocess.run(["avr-size", "-A", elf], capture_output=True, text=True, check=True).stdout
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\.\w+)\s+(\d+)", out, re.M)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("elf")
    parser.add_argument("--flash-budget", type=int, default=FLASH_BUDGET_BYTES, help="bytes (default %(default)s)")
    parser.add_argument("--ram-budget", type=int, default=RAM_BUDGET_BYTES, help="bytes of .data + .bss (default %(default)s)")
    args = parser.parse_args()
    s = sections(args.elf)
    flash = s.get(".text", 0) + s.get(".data", 0)
    ram = s.get(".data", 0) + s.get(".bss", 0)
    print(f"glove firmware: flash {flash} / {args.flash_budget} bytes, static RAM {ram} / {args.ram_budget} bytes")
    failed = []
    if flash > args.flash_budget:
        failed.append(f"flash {flash} bytes exceeds the budget of {args.flash_budget}")
    if ram > args.ram_budget:
        failed.append(f"static RAM {ram} bytes exceeds the budget of {args.ram_budget}")
    for message in failed:
        print(f"error: {message}: shrink the firmware (or raise the budget in firmware/glove/tools/check_size.py with a reason)", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
