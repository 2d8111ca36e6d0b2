"""Closing a run's links: every part at once, within a deadline, never stopped by one that fails."""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from typing import Any, Callable

#: How long the run waits for its links to close [s] (a healthy close of the demo's links takes
#: 0.3-1.6 s).
CLOSE_WAIT_S = 4.0


def glove_counters(glove: Any) -> dict:
    """The glove link's counters as plain JSON (empty if the link cannot give them)."""
    try:
        counters = glove.counters()
        fields = {f.name: getattr(counters, f.name) for f in dataclasses.fields(counters)}
        return json.loads(json.dumps({k: dict(v) if hasattr(v, "items") else v for k, v in fields.items()}, default=str))
    except Exception as exc:  # a broken link still closes; the event says why it is empty
        return {"error": str(exc)}


def close_parts(parts: dict[str, Any], event: Callable[..., None], say: Callable[[str], None],
                wait_s: float = CLOSE_WAIT_S) -> None:
    """Close every part of ``parts`` (name -> part or None) at once, waiting at most ``wait_s`` for all.

    By now every drone is down (or the link's own close lands it first); what is left is
    tearing links down, which for dead links took up to 11 s (cflib joins its threads, each
    sender waits for its queue): a part still closing then finishes in the background, and
    ``event("close_slow", part=..., waited_s=...)`` says so.
    """
    def close(name: str, part: Any) -> None:
        try:
            part.close()
        except Exception as exc:  # closing must reach every part
            say(f"  closing {name}: {exc}")

    closing = []
    for name, part in parts.items():
        if part is not None:
            thread = threading.Thread(target=close, args=(name, part), name=f"close-{name}", daemon=True)
            thread.start()
            closing.append((name, thread))
    deadline = time.monotonic() + wait_s
    for name, thread in closing:
        thread.join(max(0.0, deadline - time.monotonic()))
        if thread.is_alive():
            event("close_slow", part=name, waited_s=wait_s)
            say(f"  closing {name} takes longer than {wait_s} s: left to finish in the background")
