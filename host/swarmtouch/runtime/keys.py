"""Single keys in the flight terminal: land, emergency stop, hold and resume, without Enter.

:class:`KeyCore` is the pure part: a key and the time in, what to do out. The emergency stop cuts
every motor (the drones fall), so one stray press must not do it: the key counts only when it is
pressed twice within :data:`ESTOP_WINDOW_S`. :class:`KeyShell` is the thin part: a thread that puts
the terminal into cbreak mode (keys arrive one by one, unechoed; Ctrl-C still raises SIGINT, so
the runtime's own Ctrl-C handling stays as it is), reads stdin, and restores the terminal's modes
however it ends. With no terminal on stdin (a pipe, a service, a test) it says so once and the
flight goes on without keys.

==========  =====================================================
key         action
==========  =====================================================
``l``       land every drone and end the run (as Ctrl-C)
``e`` ``e`` emergency stop: motors off (the second press within 1 s)
``h``       hold: the formation stays where it is
``r``       resume guidance after ``h``
==========  =====================================================
"""

from __future__ import annotations

import os
import sys
import threading
from dataclasses import dataclass
from typing import Any, Callable

#: The emergency stop key counts when pressed again within this [s].
ESTOP_WINDOW_S = 1.0
#: How long the reader waits for a key before it looks whether it should stop [s].
POLL_S = 0.1
#: What the status line shows while keys are read.
KEYS_HINT = "keys: l land, e e stop motors, h hold, r resume"


@dataclass(frozen=True)
class KeyAction:
    """What one key press asks for: ``command`` (``land``, ``emergency_stop``, ``hold``,
    ``resume`` or None for nothing) and the line to tell the operator."""

    command: str | None
    text: str


class KeyCore:
    """Key presses -> actions; no terminal, no clock of its own."""

    def __init__(self, estop_window_s: float = ESTOP_WINDOW_S) -> None:
        self.estop_window_s = estop_window_s
        self._estop_armed_s: float | None = None

    def press(self, key: str, now_s: float) -> KeyAction | None:
        """One key at ``now_s`` [s]; None for a key that means nothing (it is ignored)."""
        key = key.lower()
        if key != "e":
            self._estop_armed_s = None  # another key in between: start over
        if key == "l":
            return KeyAction("land", "key l: landing every drone")
        if key == "h":
            return KeyAction("hold", "key h: holding the formation (r resumes)")
        if key == "r":
            return KeyAction("resume", "key r: resuming guidance")
        if key == "e":
            if self._estop_armed_s is not None and now_s - self._estop_armed_s <= self.estop_window_s:
                self._estop_armed_s = None
                return KeyAction("emergency_stop", "key e again: emergency stop, motors cut")
            self._estop_armed_s = now_s
            return KeyAction(None, f"key e: press e again within {self.estop_window_s:g} s to cut every motor "
                                   "(the drones fall); l lands them")
        return None


def dispatch(runtime: Any, action: KeyAction) -> str | None:
    """Carry out ``action`` on ``runtime``; returns a line to add (a refusal), or None."""
    if action.command == "land":
        runtime.request_stop(origin="keys")
    elif action.command == "emergency_stop":
        if not runtime.emergency_stop(origin="keys"):
            runtime.request_stop(origin="keys")  # nothing flying yet: the run just stops
    elif action.command == "hold":
        return runtime.request_hold(origin="keys")
    elif action.command == "resume":
        return runtime.request_resume(origin="keys")
    return None


class KeyShell:
    """Read single keys from a terminal on a thread and hand them to a runtime.

    The terminal handling (cbreak mode, escape sequences of arrow keys dropped, modes restored)
    is :class:`swarmtouch.study.keys.KeyInput`'s, which the study's answer keys use too.

    Parameters
    ----------
    runtime : Runtime
        Has ``request_stop``, ``emergency_stop``, ``request_hold`` and ``request_resume``
        (each with ``origin=``), callable from any thread.
    fd : int, optional
        The terminal's file descriptor (stdin's by default).
    say : callable
        Where lines go (the runtime's console).
    """

    def __init__(self, runtime: Any, *, fd: int | None = None, say: Callable[[str], None] = print) -> None:
        self.runtime = runtime
        self.fd = sys.stdin.fileno() if fd is None else fd
        self.say = say
        self.core = KeyCore()
        self.active = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._input = None
        self._lock = threading.Lock()

    def start(self) -> "KeyShell":
        """Put the terminal in cbreak mode and start reading; without a terminal say so once."""
        from swarmtouch.study.keys import KeyInput

        try:
            is_tty = os.isatty(self.fd)
        except (OSError, ValueError):
            is_tty = False
        if not is_tty:
            self.say("keys: stdin is not a terminal, so no flight keys (Ctrl-C or SIGTERM lands)")
            return self
        self._input = KeyInput(self.fd).__enter__()
        self.active = True
        self._thread = threading.Thread(target=self._read, name="flight-keys", daemon=True)
        self._thread.start()
        self.say(KEYS_HINT)
        return self

    def _read(self) -> None:
        from swarmtouch.study.keys import EndOfInput

        try:
            while not self._stop.is_set():
                press = self._input.read(POLL_S)
                if press is None:
                    continue
                action = self.core.press(press.key, press.t_s)
                if action is None:
                    continue
                self.say(action.text)
                refusal = dispatch(self.runtime, action)
                if refusal:
                    self.say(refusal)
        except (EndOfInput, OSError):
            pass  # the terminal went away: the flight goes on without keys
        finally:
            self._restore()

    def _restore(self) -> None:
        with self._lock:
            if self._input is not None:
                try:
                    self._input.__exit__(None, None, None)
                except OSError:
                    pass
                self.active = False

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop reading and give the terminal its modes back (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._restore()
