"""Helpers shared by the glove link tests (fixtures are in conftest.py)."""

from __future__ import annotations

import time

from swarmtouch import protocol
from swarmtouch.links.glove.link import GloveLink
from swarmtouch_sim.glove import GloveEmulator, MotorEvent
from swarmtouch_sim.glove.xbee_emulator import XBeeModuleEmulator

# Fast enough that a lost link is noticed in well under a second, slow enough for a busy CI box.
FAST_LINK = {"probe_period_ms": 150, "link_timeout_ms": 600, "reconnect_period_ms": 100}

# One frame of each kind of line damage the glove counts.
_PLAY_EI_WRONG_CRC = protocol.encode_frame(protocol.Play(protocol.PatternId.EI, 1, 0), 0)[1:-1]
GARBAGE = (b"\x00" + bytes(range(1, 200)) + b"\x00"   # longer than any frame: OVERSIZE
           + b"\x05\x01\x00"                           # a COBS block that runs past its frame: BAD_COBS
           + protocol.cobs_encode(protocol.cobs_decode(_PLAY_EI_WRONG_CRC)[:-1] + b"\x55") + b"\x00")  # BAD_CRC


def serial_settings(port: str, **link) -> dict:
    return {"transport": "serial", "port": port, **link}


def xbee_settings(xbee: XBeeModuleEmulator, **link) -> dict:
    return {"transport": "xbee", "port": xbee.port, "remote": f"{xbee.glove_address:016X}",
            "api_mode": xbee.api_mode, **link}


def run_fed(link: GloveLink, glove: GloveEmulator, total_ms: int, chunk_ms: int = 200) -> int:
    """Advance a stepped glove by ``total_ms``, a Ping before every chunk.

    The glove clock only moves in :meth:`GloveEmulator.advance`, while the host's heartbeats
    arrive in real time; the Ping guarantees a frame reached the glove in every chunk, so its
    watchdog (1000 ms) stays fed whatever the real-time scheduling.
    """
    assert chunk_ms < protocol.WATCHDOG_TIMEOUT_MS
    done = 0
    t_ms = 0
    while done < total_ms:
        step = min(chunk_ms, total_ms - done)
        link.ping(timeout_s=5.0)
        t_ms = glove.advance(step)
        done += step
    return t_ms


def expected_timeline(steps: tuple[protocol.Step, ...], t0_ms: int, duty_by_level=None) -> list[tuple[int, int, int]]:
    """(t_ms, motor, duty) the spec says a pattern produces from ``t0_ms``, from the spec's tables."""
    duty_by_level = duty_by_level or {lv.value: lv.default_duty for lv in protocol.LEVELS}
    out = []
    t = t0_ms
    for step in steps:
        active = [m for m, level in enumerate(step.levels) if level]
        out += [(t, m, duty_by_level[step.levels[m]]) for m in active]
        out += [(t + step.duration_ms, m, 0) for m in active]
        t += step.duration_ms + step.gap_ms
    return out


def timeline(events: list[MotorEvent]) -> list[tuple[int, int, int]]:
    return [(e.t_ms, e.motor, e.duty) for e in events]


def wait_until(predicate, timeout_s: float = 5.0, what: str = "condition") -> None:
    """Poll ``predicate`` until true (for results delivered on the link's callback thread)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not happen within {timeout_s} s")
        time.sleep(0.005)
