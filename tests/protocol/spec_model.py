"""Load the protocol spec's model (protocol/gen) for tests that need field types."""

from __future__ import annotations

import sys
from pathlib import Path

PROTOCOL_DIR = Path(__file__).resolve().parents[2] / "protocol"
if str(PROTOCOL_DIR) not in sys.path:
    sys.path.insert(0, str(PROTOCOL_DIR))

from gen import model  # noqa: E402

SPEC = model.load(PROTOCOL_DIR / "swarmtouch.toml")
