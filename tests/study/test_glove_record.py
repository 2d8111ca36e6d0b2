"""The motor-log reader the study tests check sessions with (``glove_record.presentations``), on
the glove emulator's stepped clock: what its real-clock run does when a busy machine starves it.

On a loaded box (load average ~10) the real-clock emulator sometimes ran a tick tens of ms late.
The firmware keeps its schedule, so the change comes late and the rest of the pattern is on
time; a reader that allowed each change only 20 ms read the late first-step off of ``fall`` as
a cut, and fall's second step as the onset of ``rise``: one play read as two, while the glove
played one and the CSV said one (``test_run``'s two failures in that run). Here the firmware
core is stalled exactly that way (``GloveEmulator.stall``), and a real second play is still told
apart from a late one.
"""

from __future__ import annotations

import time
from typing import Iterator

import pytest
import serial

from swarmtouch import protocol
from swarmtouch.study.patterns import StudyPattern
from swarmtouch_sim.glove import GloveEmulator

from tests.study.glove_record import Presentation, presentations


class SteppedGlove:
    """The emulator on its stepped clock, with raw frames written to its UART."""

    def __init__(self, glove: GloveEmulator, port: serial.Serial) -> None:
        self.glove, self._port, self._seq = glove, port, 0
        self._decoder = protocol.FrameDecoder()

    def command(self, message) -> None:
        """Send ``message`` and wait for the glove's Ack (the stepped clock stands meanwhile)."""
        self._seq += 1
        self._port.write(protocol.encode_frame(message, self._seq))
        self._port.flush()
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            for frame in self._decoder.feed(self._port.read(max(1, self._port.in_waiting))):
                if isinstance(getattr(frame, "message", None), protocol.Ack) and frame.message.seq == self._seq:
                    return
        raise AssertionError(f"no Ack of {message} within 10 s")


@pytest.fixture
def stepped(emulator_path, short_patterns) -> Iterator[SteppedGlove]:
    with GloveEmulator(clock="stepped", binary=emulator_path) as glove, \
            serial.Serial(glove.port, protocol.UART_BAUD, timeout=0.05) as port:
        stepped = SteppedGlove(glove, port)
        for pattern in short_patterns:
            stepped.command(protocol.DefinePattern(pattern.slot, tuple(pattern.steps)))
        yield stepped


def play(stepped: SteppedGlove, pattern: StudyPattern) -> int:
    t0 = stepped.glove.now_ms()
    stepped.command(protocol.Play(pattern.pattern_id, 1, 0))
    return t0


def named(short_patterns, name: str) -> StudyPattern:
    return next(p for p in short_patterns if p.name == name)


@pytest.mark.parametrize("stall_ms", [35, 55], ids=["late-off", "off-and-next-on-in-one-tick"])
def test_a_starved_tick_is_one_late_change_not_a_second_presentation(stepped, short_patterns, stall_ms):
    fall = named(short_patterns, "fall")  # [1, 5] high 60 ms, gap 40; [3] low 60 ms, gap 40
    mark = stepped.glove.mark()
    t0 = play(stepped, fall)
    stepped.glove.advance(50)
    stepped.glove.stall(stall_ms)  # no tick from t0 + 51 to t0 + 50 + stall_ms: the first step's off is late
    stepped.glove.advance(200)
    events = stepped.glove.motor_events(mark)
    first_off = min(e.t_ms for e in events if e.duty == 0)
    assert first_off == t0 + 50 + stall_ms > t0 + 60 + 20  # later than the old reader's 20 ms allowed
    assert presentations(events, short_patterns) == [Presentation("fall", t0, True)]


def test_a_second_play_is_still_a_second_presentation_and_a_stop_still_cuts(stepped, short_patterns):
    """What the reader is for: a pattern the glove really played twice (a retried Play taken
    as new, 300 ms later) reads as two, and a Stop mid-pattern as an incomplete one."""
    fall, rise = named(short_patterns, "fall"), named(short_patterns, "rise")
    mark = stepped.glove.mark()
    t0 = play(stepped, fall)
    stepped.glove.advance(300)
    t1 = play(stepped, fall)
    stepped.glove.advance(300)
    t2 = play(stepped, rise)
    stepped.glove.advance(130)  # in its second step
    stepped.command(protocol.Stop())
    stepped.glove.advance(100)
    assert presentations(stepped.glove.motor_events(mark), short_patterns) == [
        Presentation("fall", t0, True), Presentation("fall", t1, True), Presentation("rise", t2, False)]


def test_a_play_restarted_while_it_plays_is_not_read_as_one_whole_play(stepped, short_patterns):
    """A Play run twice 50 ms apart (what a retry taken as new would do) shows no new onset, the
    motors being on already, but its schedule does not fit the first play's: never one whole fall."""
    fall = named(short_patterns, "fall")
    mark = stepped.glove.mark()
    t0 = play(stepped, fall)
    stepped.glove.advance(50)
    play(stepped, fall)
    stepped.glove.advance(300)
    assert presentations(stepped.glove.motor_events(mark), short_patterns)[0] == Presentation("fall", t0, False)
