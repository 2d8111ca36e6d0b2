"""Single key presses from the terminal, with the time each one was read.

On a terminal the input is put in cbreak mode (keys arrive without Enter and are not echoed;
Ctrl-C still interrupts) and restored on exit, whatever happens. Anything else (a pipe) is
read as it comes, which is how scripted runs feed answers.
"""

from __future__ import annotations

import os
import re
import select
import termios
import time
import tty
from dataclasses import dataclass


# Arrow and function keys send escape sequences; their letters must not count as answers.
_ESCAPE_SEQUENCE = re.compile(r"\x1b(\[[0-9;?]*[ -/]*[@-~]|O.|.)?", re.S)


class EndOfInput(Exception):
    """The input was closed: no participant can answer any more."""


@dataclass(frozen=True)
class KeyPress:
    """One key: the character (lower case) and ``time.monotonic()`` when it was read [s]."""

    key: str
    t_s: float


class KeyInput:
    """Key presses from file descriptor ``fd`` (standard input by default).

    Use as a context manager, so the terminal is restored.
    """

    def __init__(self, fd: int = 0) -> None:
        self._fd = fd
        self._saved: list | None = None
        self._pending: list[str] = []
        self._partial = b""

    @property
    def is_terminal(self) -> bool:
        return os.isatty(self._fd)

    def __enter__(self) -> "KeyInput":
        if self.is_terminal:
            self._saved = termios.tcgetattr(self._fd)
            tty.setcbreak(self._fd)
        return self

    def __exit__(self, *exc_info) -> None:
        if self._saved is not None:
            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            self._saved = None

    def read(self, timeout_s: float) -> KeyPress | None:
        """The next key, waiting at most ``timeout_s``; None if none came.

        Raises
        ------
        EndOfInput
            When the input is closed.
        """
        if not self._pending:
            ready, _, _ = select.select([self._fd], [], [], max(0.0, timeout_s))
            if not ready:
                return None
            data = os.read(self._fd, 64)
            if not data:
                raise EndOfInput("the input was closed")
            text, self._partial = _decode(self._partial + data)
            text = _ESCAPE_SEQUENCE.sub("", text)
            self._pending.extend(ch.lower() for ch in text if ch.isprintable() or ch in "\r\n")
            if not self._pending:
                return None
        return KeyPress(self._pending.pop(0), time.monotonic())

    def discard(self) -> None:
        """Drop every key typed so far (type-ahead must not answer the next trial)."""
        self._pending.clear()
        if self.is_terminal:
            termios.tcflush(self._fd, termios.TCIFLUSH)
            return
        while select.select([self._fd], [], [], 0.0)[0]:
            if not os.read(self._fd, 4096):
                return


def _decode(data: bytes) -> tuple[str, bytes]:
    """Decode UTF-8, keeping an incomplete trailing character for the next read."""
    for cut in range(len(data), max(len(data) - 4, -1), -1):
        try:
            return data[:cut].decode("utf-8"), data[cut:]
        except UnicodeDecodeError:
            continue
    return data.decode("utf-8", "replace"), b""
