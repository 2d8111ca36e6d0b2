"""Run the glove's real UNO firmware in simavr and see what it does on its motor pins and UART.

The C harness (``sim/simavr/glove_harness``) loads the very ELF that gets flashed, feeds it a timed
byte script on UART0 at the link's baud rate, measures each motor pin's PWM duty over time and
captures what the firmware transmits. This module builds the script from protocol messages,
runs the harness and turns its JSON lines into duty timelines and decoded reply frames.

All times are simulated time since the AVR's reset, in microseconds (``*_us``) or milliseconds.

Example
-------
>>> script = GloveScript()
>>> play = script.send(20.0, protocol.Play(pattern=protocol.PatternId.CD, repeat=1, priority=1))
>>> script.heartbeats(270.0, 2700.0)
>>> run = run_glove(script, duration_ms=2800)
>>> run.duty_changes(motor=0)   # thumb: on at 128, off 200 ms later, ...
"""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from swarmtouch import protocol

from swarmtouch_sim.build_lock import build_dir_lock
from swarmtouch_sim.pattern_timeline import DutyChange

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_BUILD = REPO_ROOT / "build"
CPU_HZ = 16_000_000
MCU = "atmega328p"
MOTOR_PINS: tuple[int, ...] = tuple(f.pin for f in protocol.FINGERS)
SYSTEM_PACKAGES = "gcc-avr avr-libc binutils-avr arduino-core-avr simavr libsimavr-dev"


class SimavrBuildError(RuntimeError):
    """The firmware ELF or the harness did not build; the message carries make's output."""


class SimavrRunError(RuntimeError):
    """The harness failed or the firmware crashed in simulation."""


@dataclass(frozen=True)
class Artifacts:
    """The two things a simulation needs: the UNO firmware ELF and the harness binary."""

    elf: Path
    harness: Path


def _make(directory: Path, target: str | None, build_dir: Path, *variables: str) -> None:
    command = ["make", "-s", "-C", str(directory), f"BUILD={build_dir}", *variables]
    if target:
        command.append(target)
    try:
        with build_dir_lock(build_dir, target or directory.name):
            result = subprocess.run(command, capture_output=True, text=True)
    except FileNotFoundError:
        raise SimavrBuildError(f"`make` is not installed; install build-essential and {SYSTEM_PACKAGES}") from None
    if result.returncode != 0:
        raise SimavrBuildError(
            f"`{' '.join(command)}` failed (needs Debian's {SYSTEM_PACKAGES}):\n{result.stdout}\n{result.stderr}"
        )


def build(build_dir: Path | None = None, test_defs: Sequence[str] = ()) -> Artifacts:
    """Build (or bring up to date) the UNO firmware ELF and the simavr harness.

    Parameters
    ----------
    build_dir : Path, optional
        Where build outputs go; ``<repo>/build`` by default.
    test_defs : sequence of str
        Test-only defines of the firmware (``-DSWARMTOUCH_TEST_HANG_AT_MS=600``); give such a
        build its own ``build_dir``.

    Raises
    ------
    SimavrBuildError
        If this is not a source checkout or either build fails.
    """
    build_dir = Path(build_dir or DEFAULT_BUILD).resolve()
    firmware_dir = REPO_ROOT / "firmware" / "glove"
    harness_dir = REPO_ROOT / "sim" / "simavr"
    if not (firmware_dir / "Makefile").is_file() or not (harness_dir / "Makefile").is_file():
        raise SimavrBuildError(f"{REPO_ROOT} is not a SwarmTouch source checkout: the simavr glove needs firmware/ and sim/simavr/")
    _make(firmware_dir, "uno", build_dir, *([f"TEST_DEFS={' '.join(test_defs)}"] if test_defs else []))
    _make(harness_dir, None, build_dir)
    return Artifacts(build_dir / "uno" / "glove.elf", build_dir / "simavr" / "glove_harness")


def symbol_address(elf: Path, name: str) -> int:
    """Byte address of the one function in ``elf`` whose demangled name contains ``name``.

    Raises
    ------
    LookupError
        If no symbol or more than one matches (the message lists them).
    """
    out = subprocess.run(["avr-nm", "-C", str(elf)], capture_output=True, text=True, check=True).stdout
    matches = {}
    for address, symbol in re.findall(r"^([0-9a-fA-F]+) [Tt] (.+)$", out, re.M):
        if name in symbol:
            matches[symbol] = int(address, 16)
    if len(matches) != 1:
        found = ", ".join(sorted(matches)) or "none"
        raise LookupError(f"expected one function matching {name!r} in {elf.name}, found: {found}")
    return next(iter(matches.values()))


# ------------------------------------------------------------------------------------- script


@dataclass(frozen=True)
class Transmission:
    """Bytes the host puts on the wire, not before ``due_ms``.

    Attributes
    ----------
    due_ms : float
        Earliest start of the first start bit [ms since reset]; a transmission due while another
        is on the wire follows it back to back.
    data : bytes
    label : str
        What it is, for messages (a message class name or ``"raw"``).
    message : object or None
        The protocol message, if it is one.
    seq : int or None
        Its frame sequence number.
    """

    due_ms: float
    data: bytes
    label: str
    message: object | None = None
    seq: int | None = None


class GloveScript:
    """The host side of a simulation: what to send to the glove, and when.

    Frames get consecutive sequence numbers in the order they are added.
    """

    def __init__(self, first_seq: int = 0) -> None:
        self._items: list[Transmission] = []
        self._seq = first_seq

    def send(self, due_ms: float, message: object) -> Transmission:
        """Send a protocol message as one frame at ``due_ms``."""
        seq = self._seq
        self._seq = (self._seq + 1) % 256
        item = Transmission(due_ms, protocol.encode_frame(message, seq), type(message).__name__, message, seq)
        self._items.append(item)
        return item

    def send_raw(self, due_ms: float, data: bytes, label: str = "raw") -> Transmission:
        """Send arbitrary bytes (garbage, hand-made frames) at ``due_ms``."""
        if not data:
            raise ValueError("send_raw needs at least one byte")
        item = Transmission(due_ms, bytes(data), label)
        self._items.append(item)
        return item

    def heartbeats(self, start_ms: float, stop_ms: float, period_ms: float = protocol.HEARTBEAT_PERIOD_MS) -> list[Transmission]:
        """A Heartbeat every ``period_ms`` from ``start_ms`` up to (excluding) ``stop_ms``."""
        sent = []
        t_ms = start_ms
        while t_ms < stop_ms:
            sent.append(self.send(t_ms, protocol.Heartbeat()))
            t_ms += period_ms
        return sent

    @property
    def transmissions(self) -> tuple[Transmission, ...]:
        """Everything to send, in the order it goes on the wire (by due time, then as added)."""
        return tuple(sorted(self._items, key=lambda t: t.due_ms))

    def to_text(self) -> str:
        """The harness's script format: one ``<t_ms> <hex bytes>`` line per transmission."""
        return "".join(f"{t.due_ms:.4f} {t.data.hex()}\n" for t in self.transmissions)


# ------------------------------------------------------------------------------------- results


@dataclass(frozen=True)
class DutySegment:
    """From ``start_us`` on, a motor pin carries PWM of ``duty`` (0..255).

    ``high_cycles`` / ``period_cycles`` are the measured PWM high time and period in CPU cycles;
    both are 0 for a constant level (duty 0 or 255).
    """

    motor: int
    start_us: float
    duty: float
    high_cycles: int
    period_cycles: int


@dataclass(frozen=True)
class Arrival:
    """When a transmission's bytes were complete at the AVR (end of each stop bit) [us]."""

    transmission: Transmission
    byte_end_us: tuple[float, ...]

    @property
    def first_us(self) -> float:
        return self.byte_end_us[0]

    @property
    def last_us(self) -> float:
        """When the last byte was complete: the moment the glove can act on the frame."""
        return self.byte_end_us[-1]

    @property
    def last_ms(self) -> float:
        return self.last_us / 1000.0


@dataclass(frozen=True)
class Reply:
    """A frame the firmware sent (or one the host decoder dropped).

    ``start_us`` is when the firmware wrote its first byte (the leading delimiter) to UDR0,
    ``t_us`` when it wrote the closing delimiter: the host has the frame one byte time later.
    """

    start_us: float
    t_us: float
    frame: protocol.Frame | protocol.Dropped

    @property
    def message(self) -> object | None:
        return self.frame.message if isinstance(self.frame, protocol.Frame) else None


@dataclass(frozen=True)
class GloveRun:
    """Everything one simulation recorded.

    Attributes
    ----------
    segments : tuple of tuple of DutySegment
        Per motor, the duty segments in time order; the first starts at 0 (off at reset).
    arrivals : tuple of Arrival
        One per script transmission, in wire order.
    replies : tuple of Reply
        The firmware's transmissions decoded by the host's :class:`protocol.FrameDecoder`.
    tx : tuple of (t_us, byte)
        Raw UART TX bytes, timed when the firmware wrote them to UDR0.
    uart_ready_us : float
        When the firmware enabled its UART receiver.
    end_us, wall_s : float
        Simulated time reached, and the wall-clock time the simulation took.
    warnings : tuple of str
    probes : dict
        Function probe statistics by name (see ``sim/simavr/probe.h``).
    calls : tuple of (name, t_us)
        Logged probe calls.
    rx_backlog : int
        Bytes that arrived while the firmware had not yet read the previous one.
    stack_bytes : int
        Deepest stack the firmware used (RAMEND minus the lowest stack pointer seen).
    eeprom : bytes
        The EEPROM at the end: pass it to the next :func:`run_glove` to simulate a power cycle.
    resets_us : tuple of float
        When the MCU reset during the run (its watchdog), simulated time [us].
    """

    segments: tuple[tuple[DutySegment, ...], ...]
    arrivals: tuple[Arrival, ...]
    replies: tuple[Reply, ...]
    tx: tuple[tuple[float, int], ...]
    uart_ready_us: float
    end_us: float
    wall_s: float
    warnings: tuple[str, ...] = ()
    probes: dict = field(default_factory=dict)
    calls: tuple[tuple[str, float], ...] = ()
    rx_backlog: int = 0
    stack_bytes: int = 0
    eeprom: bytes = b""
    resets_us: tuple[float, ...] = ()

    def arrival(self, transmission: Transmission) -> Arrival:
        """The arrival of ``transmission`` (the object :class:`GloveScript` returned)."""
        for a in self.arrivals:
            if a.transmission is transmission:
                return a
        raise KeyError(f"{transmission.label} due at {transmission.due_ms} ms was not sent before the simulation ended")

    def duty_changes(self, motor: int, start_ms: float = 0.0, end_ms: float = float("inf")) -> tuple[DutyChange, ...]:
        """Motor ``motor``'s measured duty changes with ``start_ms <= t < end_ms`` (the reset state excluded)."""
        return tuple(
            DutyChange(motor, s.start_us / 1000.0, s.duty)
            for s in self.segments[motor][1:]
            if start_ms <= s.start_us / 1000.0 < end_ms
        )

    def all_duty_changes(self, start_ms: float = 0.0, end_ms: float = float("inf")) -> tuple[tuple[DutyChange, ...], ...]:
        """:meth:`duty_changes` for every motor."""
        return tuple(self.duty_changes(m, start_ms, end_ms) for m in range(len(self.segments)))

    def messages(self, cls: type, start_ms: float = 0.0, end_ms: float = float("inf")) -> list[tuple[float, object]]:
        """Replies of message class ``cls`` that began with ``start_ms <= t < end_ms``, as ``(t_ms, message)``."""
        return [
            (r.start_us / 1000.0, r.message)
            for r in self.replies
            if isinstance(r.message, cls) and start_ms <= r.start_us / 1000.0 < end_ms
        ]


def parse_output(lines: Iterable[str], script: GloveScript, pin_count: int) -> GloveRun:
    """Turn the harness's JSON lines into a :class:`GloveRun`.

    Raises
    ------
    SimavrRunError
        If the firmware crashed or the output is incomplete.
    """
    items = script.transmissions
    segments: list[list[DutySegment]] = [[] for _ in range(pin_count)]
    byte_ends: list[list[float]] = [[] for _ in items]
    tx: list[tuple[float, int]] = []
    warnings: list[str] = []
    probes: dict = {}
    calls: list[tuple[str, float]] = []
    resets_us: list[float] = []
    uart_ready_us = end_us = wall_s = None
    rx_backlog = stack_bytes = 0
    for text in lines:
        record = json.loads(text)
        kind = record["type"]
        if kind == "duty":
            segments[record["motor"]].append(
                DutySegment(record["motor"], record["t_us"], record["duty"], record["high_cycles"], record["period_cycles"])
            )
        elif kind == "rx":
            # to_text() writes one line per transmission, so script line N is transmission N-1
            byte_ends[record["line"] - 1].append(record["t_us"])
        elif kind == "tx":
            tx.append((record["t_us"], record["byte"]))
        elif kind == "uart_ready":
            uart_ready_us = record["t_us"] if uart_ready_us is None else uart_ready_us  # the first; again after a reset
        elif kind == "reset":
            resets_us.append(record["t_us"])
        elif kind == "warning":
            warnings.append(record["message"])
        elif kind == "probe":
            probes[record["name"]] = record
        elif kind == "call":
            calls.append((record["name"], record["t_us"]))
        elif kind == "error":
            raise SimavrRunError(record["message"])
        elif kind == "end":
            end_us, wall_s = record["t_us"], record.get("wall_s", 0.0)
            rx_backlog = record.get("rx_backlog", 0)
            stack_bytes = record.get("stack_bytes", 0)
    if end_us is None:
        raise SimavrRunError("the harness output ends without its 'end' record: it was killed or crashed")
    for per_motor in segments:
        per_motor.sort(key=lambda s: s.start_us)
    arrivals = tuple(Arrival(item, tuple(ends)) for item, ends in zip(items, byte_ends) if len(ends) == len(item.data))
    return GloveRun(
        segments=tuple(tuple(s) for s in segments),
        arrivals=arrivals,
        replies=tuple(_decode_replies(tx)),
        tx=tuple(tx),
        uart_ready_us=uart_ready_us if uart_ready_us is not None else float("nan"),
        end_us=end_us,
        wall_s=wall_s,
        warnings=tuple(warnings),
        probes=probes,
        calls=tuple(calls),
        rx_backlog=rx_backlog,
        stack_bytes=stack_bytes,
        resets_us=tuple(resets_us),
    )


def _decode_replies(tx: Sequence[tuple[float, int]]) -> list[Reply]:
    decoder = protocol.FrameDecoder()
    replies = []
    start_us = None
    for t_us, byte in tx:
        start_us = t_us if start_us is None else start_us
        frames = decoder.feed(bytes([byte]))
        for frame in frames:
            replies.append(Reply(start_us, t_us, frame))
        if frames:
            start_us = None
    return replies


# ------------------------------------------------------------------------------------- running


def run_glove(
    script: GloveScript,
    duration_ms: float,
    *,
    artifacts: Artifacts | None = None,
    pins: Sequence[int] = MOTOR_PINS,
    baud: float = protocol.UART_BAUD,
    probes: Sequence[tuple[str, int]] = (),
    logged_probes: Sequence[tuple[str, int]] = (),
    eeprom: bytes | None = None,
    extra_args: Sequence[str] = (),
    timeout_s: float | None = None,
) -> GloveRun:
    """Simulate the glove firmware for ``duration_ms`` of AVR time while the host sends ``script``.

    Parameters
    ----------
    script : GloveScript
    duration_ms : float
        Simulated time to run [ms since reset].
    artifacts : Artifacts, optional
        Firmware and harness; built with :func:`build` when omitted.
    pins : sequence of int
        UNO pins of motors 0.. (the spec's finger pins by default).
    baud : float
        The host's baud rate; bytes are 10 bit times apart when back to back.
    probes, logged_probes : sequence of (name, byte address)
        Functions to count cycles around (logged ones also report each call).
    eeprom : bytes, optional
        EEPROM contents at power-up (e.g. a previous run's ``eeprom``); blank (0xFF) by default.
    timeout_s : float, optional
        Wall-clock limit; by default 20 s plus 3x the simulated time.

    Raises
    ------
    SimavrRunError
        If the harness fails, times out or the firmware crashes.
    """
    artifacts = artifacts or build()
    with tempfile.TemporaryDirectory(prefix="swarmtouch-simavr-") as tmp:
        script_path = Path(tmp) / "script.txt"
        script_path.write_text(script.to_text())
        command = [
            str(artifacts.harness), "--elf", str(artifacts.elf), "--mcu", MCU, "--freq", str(CPU_HZ),
            "--duration-ms", f"{duration_ms}", "--script", str(script_path), "--baud", f"{baud}",
        ]
        for pin in pins:
            command += ["--pin", str(pin)]
        for name, address in probes:
            command += ["--probe", f"{name}=0x{address:x}"]
        for name, address in logged_probes:
            command += ["--probe-log", f"{name}=0x{address:x}"]
        eeprom_out = Path(tmp) / "eeprom-out.bin"
        command += ["--eeprom-out", str(eeprom_out)]
        if eeprom is not None:
            eeprom_in = Path(tmp) / "eeprom-in.bin"
            eeprom_in.write_bytes(eeprom)
            command += ["--eeprom-in", str(eeprom_in)]
        command += list(extra_args)
        timeout_s = timeout_s if timeout_s is not None else 20.0 + 3.0 * duration_ms / 1000.0
        try:
            result = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise SimavrRunError(f"the simulation of {duration_ms} ms did not finish within {timeout_s:.0f} s of wall time") from None
        if result.returncode not in (0, 4):
            raise SimavrRunError(f"glove_harness exited with {result.returncode}:\n{result.stderr}")
        run = parse_output(result.stdout.splitlines(), script, len(pins))
        return dataclasses.replace(run, eeprom=eeprom_out.read_bytes())


def replay_edges(edges: Iterable[tuple[int, int, int]], *, pin_count: int, harness: Path, end_cycle: int = 0,
                 extra_args: Sequence[str] = ()) -> tuple[tuple[DutySegment, ...], ...]:
    """Run only the harness's duty meter on ``(motor, cycle, level)`` edges (no simulation).

    This is how the measurement itself is tested with waveforms whose duty is known.
    """
    text = "".join(f"{m} {c} {lv}\n" for m, c, lv in edges)
    command = [str(harness), "--replay-edges", "-", "--freq", str(CPU_HZ), "--duration-ms", f"{end_cycle / CPU_HZ * 1000.0}"]
    command += [a for pin in range(pin_count) for a in ("--pin", str(pin))]
    command += list(extra_args)
    result = subprocess.run(command, input=text, capture_output=True, text=True, timeout=60)
    if result.returncode != 0:
        raise SimavrRunError(f"glove_harness --replay-edges failed:\n{result.stderr}")
    return parse_output(result.stdout.splitlines(), GloveScript(), pin_count).segments
