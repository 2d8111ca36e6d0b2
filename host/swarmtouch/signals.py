"""Ctrl-C and SIGTERM for every long-running command: one helper, used by all of them.

:class:`Interrupts` is a context manager. Inside the block SIGINT and SIGTERM no longer raise
``KeyboardInterrupt`` or kill the process: each one is counted, sets :attr:`Interrupts.event`,
and calls ``on_signal(count, name)`` if given (the runtime lands on the first press and cuts the
motors on the second). On leaving the block, even by an exception, the handlers that were
installed before are put back.

Python delivers signals to the main thread only, so outside it the block installs nothing (and
says so in :attr:`Interrupts.installed`); the caller's own stop paths still work.

>>> import os, signal
>>> before = signal.getsignal(signal.SIGTERM)
>>> with Interrupts() as interrupts:
...     os.kill(os.getpid(), signal.SIGTERM)
...     _ = interrupts.event.wait(5.0)
>>> interrupts.count, interrupts.last, signal.getsignal(signal.SIGTERM) is before
(1, 'SIGTERM', True)
"""

from __future__ import annotations

import signal
import threading
from types import FrameType
from typing import Callable

#: The signals a command treats as "stop, cleanly".
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupts:
    """Count SIGINT/SIGTERM within a ``with`` block instead of dying; restore the old handlers after.

    Parameters
    ----------
    on_signal : callable, optional
        ``on_signal(count, name)`` on each signal, in the main thread, between two bytecodes of
        whatever it was running: keep it short (set flags, queue a command, print a line).
    event : threading.Event, optional
        Set on the first signal (a new one by default): ``wait`` on it, or pass one the code
        in the block already watches.
    signals : tuple of signal numbers
        Which signals (default SIGINT and SIGTERM).

    Attributes
    ----------
    count : int
        Signals received so far.
    last : str or None
        The name of the last one (``"SIGINT"``, ``"SIGTERM"``).
    event : threading.Event
    installed : bool
        The handlers are in place (False outside the main thread).
    """

    def __init__(self, on_signal: Callable[[int, str], None] | None = None, *,
                 event: threading.Event | None = None, signals: tuple[int, ...] = STOP_SIGNALS) -> None:
        self.on_signal = on_signal
        self.event = event if event is not None else threading.Event()
        self.signals = tuple(signals)
        self.count = 0
        self.last: str | None = None
        self.installed = False
        self._previous: dict[int, object] = {}

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        self.count += 1
        self.last = signal.Signals(signum).name
        self.event.set()
        if self.on_signal is not None:
            self.on_signal(self.count, self.last)

    def __enter__(self) -> "Interrupts":
        if threading.current_thread() is threading.main_thread():
            try:
                for signum in self.signals:
                    self._previous[signum] = signal.signal(signum, self._handle)
            except BaseException:
                self._restore()
                raise
            self.installed = True
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._restore()

    def _restore(self) -> None:
        previous, self._previous = self._previous, {}
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        self.installed = False
