"""Turn termination signals into ``KeyboardInterrupt``, so ``with`` blocks land the drones.

Ctrl-C already raises ``KeyboardInterrupt`` in the main thread; ``kill`` (SIGTERM) and a closed
terminal (SIGHUP) do not, and would end the process with the drones still flying.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator


def _raise_interrupt(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def termination_signals_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise ``KeyboardInterrupt`` in the main thread.

    Outside the main thread this does nothing (Python only delivers signals there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    wanted = [s for s in (signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None]
    previous = {s: signal.signal(s, _raise_interrupt) for s in wanted}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
