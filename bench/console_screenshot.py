#!/usr/bin/env python3
"""The README's console screenshot: the demo with ``--console``, Chromium showing it mid-sweep.

    python bench/console_screenshot.py [--out docs/figures/console.png] [--at 7.0] [--obstacles FILE.csv]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "host"), str(ROOT / "sim"), str(ROOT / "tests" / "console")]

from console_browser_kit import DemoWithConsole, chromium, wait_for  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "console.png")
    parser.add_argument("--at", type=float, default=7.0, help="seconds into guidance")
    parser.add_argument("--obstacles", type=Path, help="obstacle CSV for the demo to fly round")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        extra = ("--obstacles", str(args.obstacles)) if args.obstacles else ()
        demo = DemoWithConsole(Path(tmp) / "runs", *extra, guidance_s=args.at + 5.0)
        driver = None
        try:
            driver = chromium(Path(tmp) / "profile")
            driver.get(demo.url)
            wait_for(lambda: driver.execute_script(
                "const s = window.swarmtouchConsole.last; return s && s.guidance_s !== null && s.guidance_s >= %f"
                % args.at), 120, "the moment to take the screenshot")
            try:  # a moment with a fingertip driven, if one comes within 8 s
                wait_for(lambda: driver.execute_script(
                    "return document.querySelector('#glove .fingertip[data-level]:not([data-level=\"0\"])')"),
                    8, "a fingertip driven", poll_s=0.05)
            except AssertionError:
                pass
            driver.save_screenshot(str(args.out))
            print(f"console screenshot: {args.out}")
        finally:
            if driver is not None:
                driver.quit()
            demo.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
