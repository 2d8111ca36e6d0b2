"""Run the glove emulator (the firmware's core, compiled natively) and watch its motors.

::

    with GloveEmulator(clock="stepped") as glove:     # builds build/sim/glove_emulator if needed
        link = GloveLink(parse_glove_config({"port": glove.port}))
        ...
        glove.advance(300)                            # stepped clock: 300 glove milliseconds
        glove.motor_events()                          # every duty change, with glove and host time

The emulator prints one JSON object per line; a thread here collects them, so motor events
are available to tests and benchmarks without ever blocking the emulator.
"""

from __future__ import annotations

import json
import queue
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from swarmtouch_sim.glove.build import emulator_binary

_READY_TIMEOUT_S = 10.0
_REPLY_TIMEOUT_S = 10.0


class GloveEmulatorError(RuntimeError):
    """The emulator failed to start, died, or refused a control command."""


@dataclass(frozen=True)
class MotorEvent:
    """One duty change on one motor.

    Attributes
    ----------
    t_ms : int
        The glove's clock when it happened [ms].
    mono_s : float
        The host's CLOCK_MONOTONIC when the emulator processed it [s] (``time.monotonic()``).
    motor : int
        0 = thumb .. 4 = little.
    duty : int
        PWM duty 0..255.
    """

    t_ms: int
    mono_s: float
    motor: int
    duty: int


class GloveEmulator:
    """The glove emulator as a child process, its UART on a new pty.

    Parameters
    ----------
    clock : {"real", "stepped"}
        Real time, or a clock that moves only when :meth:`advance` is called.
    baud : int
        Pace the UART at this speed in both directions (real clock only); 0 = as fast as the pty.
    start_ms : int
        The glove clock at start.
    link_path : str or Path, optional
        Also make this symlink to the pty (a stable port name).
    eeprom_path : str or Path, optional
        File backing the EEPROM, so calibration survives a restart.
    eeprom_fails : bool
        Drop every EEPROM write (a worn-out cell): saving calibration is then nacked.
    supply_mv : int
        The supply voltage the glove reports in Status [mV] (:meth:`set_supply_mv` changes it).
    binary : Path, optional
        The emulator executable; built with make when not given.
    """

    def __init__(self, *, clock: str = "real", baud: int = 0, start_ms: int = 0, link_path: str | Path | None = None,
                 eeprom_path: str | Path | None = None, eeprom_fails: bool = False, supply_mv: int = 5000,
                 binary: Path | None = None) -> None:
        if clock not in ("real", "stepped"):
            raise ValueError(f"clock = {clock!r}: expected 'real' or 'stepped'")
        self.clock = clock
        self._args = ["--clock", clock, "--start-ms", str(start_ms)]
        if baud:
            self._args += ["--baud", str(baud)]
        if link_path is not None:
            self._args += ["--link", str(link_path)]
        if eeprom_path is not None:
            self._args += ["--eeprom", str(eeprom_path)]
        if eeprom_fails:
            self._args.append("--eeprom-fails")
        self._args += ["--supply-mv", str(int(supply_mv))]
        self._binary = binary
        self._process: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None
        self._lock = threading.Condition()
        self._events: list[MotorEvent] = []
        self._replies: queue.SimpleQueue = queue.SimpleQueue()
        self._errors: list[str] = []
        self._control_lock = threading.Lock()
        self.ready: dict = {}

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> "GloveEmulator":
        """Start the process and wait until its pty is ready."""
        binary = self._binary or emulator_binary()
        self._process = subprocess.Popen([str(binary), *self._args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True, bufsize=1)
        self._reader = threading.Thread(target=self._read_loop, name="glove-emulator-stdout", daemon=True)
        self._reader.start()
        try:
            first = self._replies.get(timeout=_READY_TIMEOUT_S)
        except queue.Empty:
            self.close()
            raise GloveEmulatorError(f"the glove emulator did not start within {_READY_TIMEOUT_S} s") from None
        if first.get("type") != "ready":
            stderr = self._stderr()
            self.close()
            raise GloveEmulatorError(f"the glove emulator failed to start: {first.get('message', first)} {stderr}")
        self.ready = first
        self.mark()  # the power-up motor-off changes are read before start() returns
        return self

    def close(self) -> None:
        """Stop the process (end of input, then terminate if needed)."""
        process, self._process = self._process, None
        if process is None:
            return
        try:
            process.stdin.close()
        except OSError:
            pass
        try:
            process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            process.terminate()
            process.wait(timeout=2.0)
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        process.stdout.close()
        process.stderr.close()

    def __enter__(self) -> "GloveEmulator":
        return self.start() if self._process is None else self

    def __exit__(self, *exc_info) -> None:
        self.close()

    @property
    def port(self) -> str:
        """The serial port to open (the pty, or the symlink to it)."""
        return self.ready["port"]

    @property
    def running(self) -> bool:
        return self._process is not None and self._process.poll() is None

    # ------------------------------------------------------------------ motor events

    def motor_events(self, since: int = 0) -> list[MotorEvent]:
        """Duty changes from index ``since`` on (see :meth:`mark`)."""
        with self._lock:
            return self._events[since:]

    def mark(self) -> int:
        """The index the next motor event will have.

        Asks the emulator first, so every change it made before this call is counted, however
        far behind the thread reading its output is.
        """
        if self.running:
            self.now_ms()
        with self._lock:
            return len(self._events)

    def duties(self) -> tuple[int, ...]:
        """Every motor's current duty, as the events say."""
        self.mark()  # read every change made so far
        duty = [0] * int(self.ready.get("motor_count", 5))
        for event in self.motor_events():
            duty[event.motor] = event.duty
        return tuple(duty)

    def wait_for(self, predicate: Callable[[list[MotorEvent]], bool], timeout_s: float, since: int = 0) -> list[MotorEvent]:
        """Wait until ``predicate(events since `since`)`` holds; returns those events.

        Raises
        ------
        TimeoutError
            With the events seen, when it does not hold within ``timeout_s``.
        """
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while True:
                events = self._events[since:]
                if predicate(events):
                    return events
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"motor events did not match within {timeout_s} s; saw {events}")
                self._lock.wait(left)

    @property
    def errors(self) -> list[str]:
        """Error lines the emulator printed."""
        with self._lock:
            return list(self._errors)

    # ------------------------------------------------------------------ control

    def advance(self, ms: int) -> int:
        """Stepped clock: process waiting UART bytes, then move the glove clock on by ``ms``; returns it."""
        return int(self._control(f"advance {int(ms)}", "time")["t_ms"])

    def stall(self, ms: int) -> int:
        """Stepped clock: as :meth:`advance`, but the core ticks once, ``ms`` later: what the
        real-time emulator does when a busy host does not run it for that long; returns the clock."""
        return int(self._control(f"stall {int(ms)}", "time")["t_ms"])

    def now_ms(self) -> int:
        """The glove clock [ms]."""
        return int(self._control("now", "time")["t_ms"])

    def counters(self) -> dict:
        """The glove's own frame counters (frames_ok, bad_crc, ..., watchdog_stops) and what plays."""
        return self._control("counters", "counters")

    def set_supply_mv(self, mv: int) -> None:
        """Set the supply voltage the glove measures (reported in Status) [mV]."""
        self._control(f"supply {int(mv)}", "supply")

    def reset(self) -> None:
        """Power-cycle the glove: its core starts again from EEPROM (RAM, custom patterns and
        what was playing are gone) and announces itself with Boot; the port stays open."""
        self._control("reset", "reset")

    def _control(self, command: str, reply_type: str) -> dict:
        process = self._process
        if process is None or process.poll() is not None:
            raise GloveEmulatorError(f"the glove emulator is not running ({self._stderr()})")
        with self._control_lock:
            process.stdin.write(command + "\n")
            process.stdin.flush()
            try:
                reply = self._replies.get(timeout=_REPLY_TIMEOUT_S)
            except queue.Empty:
                raise GloveEmulatorError(f"no reply to {command!r} from the glove emulator") from None
        if reply.get("type") != reply_type:
            raise GloveEmulatorError(f"{command!r}: {reply.get('message', reply)}")
        return reply

    # ------------------------------------------------------------------ stdout

    def _read_loop(self) -> None:
        process = self._process
        assert process is not None
        for line in process.stdout:
            try:
                item = json.loads(line)
            except json.JSONDecodeError:
                item = {"type": "error", "message": f"unreadable line: {line.strip()!r}"}
            kind = item.get("type")
            if kind == "motor":
                with self._lock:
                    self._events.append(MotorEvent(item["t_ms"], item["mono_s"], item["motor"], item["duty"]))
                    self._lock.notify_all()
                continue
            if kind == "error":
                with self._lock:
                    self._errors.append(item.get("message", ""))
            self._replies.put(item)
        self._replies.put({"type": "error", "message": "the glove emulator exited"})
        with self._lock:
            self._lock.notify_all()

    def _stderr(self) -> str:
        process = self._process
        if process is None or process.poll() is None:
            return ""
        try:
            return process.stderr.read().strip()
        except (OSError, ValueError):
            return ""
