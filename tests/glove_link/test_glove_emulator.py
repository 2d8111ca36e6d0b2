"""The glove emulator on its own, driven with raw pyserial frames: the firmware's core as the
board runs it (watchdog, garbage counting, clock wraparound, EEPROM, UART pacing, control errors)."""

from __future__ import annotations

import json
import socket
import subprocess
import time

import pytest
import serial

from swarmtouch import protocol
from swarmtouch_sim.glove import GloveEmulator, GloveEmulatorError
from swarmtouch_sim.glove.line_proxy import with_schema_hash

from tests.glove_link.glove_helpers import expected_timeline, timeline


def read_frames(port: serial.Serial, decoder: protocol.FrameDecoder, count: int, timeout_s: float = 5.0) -> list:
    """The next ``count`` frames, without the power-up Boot (which comes first, or was sent before
    the port opened and is gone, depending on timing)."""
    frames: list = []
    deadline = time.monotonic() + timeout_s
    while len(frames) < count and time.monotonic() < deadline:
        frames += [f for f in decoder.feed(port.read(max(1, port.in_waiting)))
                   if not isinstance(getattr(f, "message", None), protocol.Boot)]
    return frames


@pytest.fixture
def raw_port(stepped_glove):
    with serial.Serial(stepped_glove.port, protocol.UART_BAUD, timeout=0.05) as port:
        yield port


def send(port: serial.Serial, message, seq: int) -> None:
    port.write(protocol.encode_frame(message, seq))
    port.flush()


def test_watchdog_stops_motors_exactly_watchdog_timeout_after_the_last_frame(stepped_glove, raw_port):
    decoder = protocol.FrameDecoder()
    t0 = stepped_glove.now_ms()
    send(raw_port, protocol.Play(protocol.PatternId.EI, 0, 0), 1)  # loop until stopped
    assert [type(f.message) for f in read_frames(raw_port, decoder, 2)] == [protocol.Ack, protocol.Event]
    mark = stepped_glove.mark()
    stepped_glove.advance(protocol.WATCHDOG_TIMEOUT_MS - 1)
    before = stepped_glove.motor_events(mark)
    assert stepped_glove.duties() != (0,) * protocol.MOTOR_COUNT, "the pattern should still be playing"
    stepped_glove.advance(1)
    stopped = stepped_glove.motor_events(mark + len(before))
    assert stepped_glove.duties() == (0,) * protocol.MOTOR_COUNT
    assert {e.t_ms for e in stopped} == {t0 + protocol.WATCHDOG_TIMEOUT_MS}
    event = read_frames(raw_port, decoder, 1)[0].message
    assert (event.kind, event.pattern, event.uptime_ms) == (protocol.EventKind.WATCHDOG, protocol.PatternId.EI,
                                                            t0 + protocol.WATCHDOG_TIMEOUT_MS)
    assert stepped_glove.counters()["watchdog_stops"] == 1


def test_garbage_is_counted_by_reason_and_the_next_frame_plays(stepped_glove, raw_port):
    good = protocol.encode_frame(protocol.Play(protocol.PatternId.CD, 1, 0), 7)
    flipped = bytearray(good)
    flipped[5] ^= 0x01  # one bit garbled in flight: the CRC catches it
    raw_port.write(bytes(flipped) + b"\x00" + bytes(range(1, 200)) + b"\x00" + b"\x05\x01\x00")
    mark = stepped_glove.mark()
    t0 = stepped_glove.now_ms()
    raw_port.write(good)
    decoder = protocol.FrameDecoder()
    ack = read_frames(raw_port, decoder, 1)[0].message
    assert ack == protocol.Ack(seq=7, msg_id=protocol.Play.MSG_ID)
    counters = stepped_glove.counters()
    assert (counters["bad_crc"], counters["oversize"], counters["bad_cobs"], counters["frames_ok"]) == (1, 1, 1, 1)
    stepped_glove.advance(1000)
    assert timeline(stepped_glove.motor_events(mark))[:2] == expected_timeline(protocol.BUILTIN_PATTERNS["CD"].steps, t0)[:2]


def test_foreign_schema_frame_is_answered_with_identity(stepped_glove, raw_port):
    foreign = with_schema_hash(protocol.encode_frame(protocol.GetStatus(), 3)[1:-1], 0x12345678)
    raw_port.write(b"\x00" + foreign + b"\x00")
    identity = read_frames(raw_port, protocol.FrameDecoder(), 1)[0].message
    assert isinstance(identity, protocol.Identity) and identity.schema_hash == protocol.SCHEMA_HASH
    assert stepped_glove.counters()["bad_schema"] == 1


def test_timeline_is_exact_across_the_32_bit_millisecond_wraparound(emulator_path):
    start = 2**32 - 500  # the pattern starts 500 ms before millis() wraps
    with GloveEmulator(clock="stepped", start_ms=start, binary=emulator_path) as glove, \
            serial.Serial(glove.port, protocol.UART_BAUD, timeout=0.05) as port:
        mark = glove.mark()
        send(port, protocol.Play(protocol.PatternId.EC, 1, 0), 1)
        read_frames(port, protocol.FrameDecoder(), 2)
        for _ in range(15):  # 3 s, fed every 200 ms
            send(port, protocol.Heartbeat(), 2)
            glove.advance(200)
        expected = [(t % 2**32, m, d) for t, m, d in expected_timeline(protocol.BUILTIN_PATTERNS["EC"].steps, start)]
        assert timeline(glove.motor_events(mark)) == expected


def test_saved_calibration_survives_an_emulator_restart(emulator_path, tmp_path):
    eeprom = tmp_path / "eeprom.bin"
    duty = tuple(range(100, 115))
    with GloveEmulator(clock="stepped", eeprom_path=eeprom, binary=emulator_path) as glove, \
            serial.Serial(glove.port, protocol.UART_BAUD, timeout=0.05) as port:
        send(port, protocol.SetCalibration(duty, 10, 1), 1)
        assert read_frames(port, protocol.FrameDecoder(), 1)[0].message == protocol.Ack(1, protocol.SetCalibration.MSG_ID)
    with GloveEmulator(clock="stepped", eeprom_path=eeprom, binary=emulator_path) as glove, \
            serial.Serial(glove.port, protocol.UART_BAUD, timeout=0.05) as port:
        send(port, protocol.GetCalibration(), 1)
        calibration = read_frames(port, protocol.FrameDecoder(), 1)[0].message
    assert calibration == protocol.Calibration(duty, 10, protocol.CalibrationSource.EEPROM)


def test_failing_eeprom_is_nacked_storage_failed(emulator_path):
    with GloveEmulator(clock="stepped", eeprom_fails=True, binary=emulator_path) as glove, \
            serial.Serial(glove.port, protocol.UART_BAUD, timeout=0.05) as port:
        send(port, protocol.SetCalibration(tuple(range(15)), 0, 1), 4)
        nack = read_frames(port, protocol.FrameDecoder(), 1)[0].message
    assert nack == protocol.Nack(4, protocol.SetCalibration.MSG_ID, protocol.NackReason.STORAGE_FAILED)


def test_baud_pacing_spaces_bytes_as_the_uart_does(emulator_path):
    with GloveEmulator(clock="real", baud=protocol.UART_BAUD, binary=emulator_path) as glove, \
            serial.Serial(glove.port, protocol.UART_BAUD, timeout=0.05) as port:
        frames = b"".join(protocol.encode_frame(protocol.Ping(n), n) for n in range(40))
        start = time.monotonic()
        port.write(frames)
        replies = read_frames(port, protocol.FrameDecoder(), 40, timeout_s=10.0)
        elapsed_s = time.monotonic() - start
    assert len(replies) == 40
    wire_s = len(frames) * 10 / protocol.UART_BAUD  # 8N1: ten bit times a byte
    assert elapsed_s >= 0.9 * wire_s, f"{len(frames)} bytes took {elapsed_s:.4f} s, the wire needs {wire_s:.4f} s"


def test_stepped_clock_commands_are_refused_on_a_real_clock(real_glove):
    with pytest.raises(GloveEmulatorError, match="advance needs --clock stepped"):
        real_glove.advance(10)


def test_bad_command_line_says_what_is_wrong(emulator_path):
    result = subprocess.run([str(emulator_path), "--clock", "fast"], capture_output=True, text=True, timeout=10)
    assert result.returncode == 2 and "--clock must be real or stepped" in result.stderr


def test_uart_on_an_inherited_fd_answers_like_the_pty(emulator_path):
    host_end, glove_end = socket.socketpair()
    process = subprocess.Popen([str(emulator_path), "--clock", "stepped", "--uart-fd", str(glove_end.fileno())],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, pass_fds=[glove_end.fileno()])
    glove_end.close()
    try:
        ready = json.loads(process.stdout.readline())
        assert ready["type"] == "ready" and ready["port"].startswith("fd:")
        host_end.sendall(protocol.encode_frame(protocol.Identify(), 0))
        host_end.settimeout(5.0)
        decoder = protocol.FrameDecoder()
        frames: list = []
        while len(frames) < 2:
            frames += decoder.feed(host_end.recv(256))
        assert [type(f.message) for f in frames] == [protocol.Boot, protocol.Identity]  # power-up, then the answer
        assert frames[1].message.schema_hash == protocol.SCHEMA_HASH
    finally:
        process.stdin.close()
        assert process.wait(timeout=5) == 0
        process.stdout.close()
        host_end.close()
