"""The MCU watchdog in the real UNO binary (simavr): a hung main loop resets the MCU, and the
motors are off from the reset on.

A test-only build (``-DSWARMTOUCH_TEST_HANG_AT_MS``, firmware/glove/src/main.cpp) hangs loop()
once, in the middle of a pulse of a looping pattern: without the watchdog nothing would ever
turn that motor off (the link watchdog runs in the loop too). The board build, fed the same
script, must never reset. The pure parts, on a simulated clock:
``firmware/glove/test/test_glove/test_mcu_watchdog.cpp``.
"""

from __future__ import annotations

import pytest

from swarmtouch import protocol

from swarmtouch_sim import simavr_glove
from swarmtouch_sim.glove_scenarios import BOOT_MS

PATTERN = protocol.BUILTIN_PATTERNS["CC"]  # 300 ms pulses on motors 0 and 4, then 1 and 3, looping
HANG_AT_MS = 1000  # inside the pattern's second pulse (922-1222 ms after reset in this script)
RUN_MS = 3000.0
#: The watchdog's 250 ms step runs on the 128 kHz oscillator: 32768 cycles, 256 ms (datasheet
#: table 10-3); the real chip's oscillator is within +-10 % of that at 5 V.
WDT_MS = 256.0


def _script() -> simavr_glove.GloveScript:
    script = simavr_glove.GloveScript()
    script.send(BOOT_MS, protocol.Play(pattern=PATTERN.id, repeat=0, priority=1))
    script.heartbeats(BOOT_MS + protocol.HEARTBEAT_PERIOD_MS, RUN_MS)  # the host keeps talking
    script.send(2000.0, protocol.Ping(nonce=7))
    return script


def _duty_at(run: simavr_glove.GloveRun, motor: int, t_ms: float) -> float:
    duty = 0.0
    for segment in run.segments[motor]:
        if segment.start_us / 1000.0 <= t_ms:
            duty = segment.duty
    return duty


@pytest.fixture(scope="module")
def hung_run():
    defines = [f"-DSWARMTOUCH_TEST_HANG_AT_MS={HANG_AT_MS}"]
    # Its own build directory, named by the define (make does not see a changed define).
    artifacts = simavr_glove.build(simavr_glove.DEFAULT_BUILD / f"test-hang-{HANG_AT_MS}", test_defs=defines)
    return simavr_glove.run_glove(_script(), RUN_MS, artifacts=artifacts)


def test_a_hung_loop_is_reset_by_the_watchdog_and_the_motors_are_off_from_then_on(hung_run):
    run = hung_run
    on_at_hang = [m for m in range(protocol.MOTOR_COUNT) if _duty_at(run, m, HANG_AT_MS) > 0]
    assert on_at_hang, "the scenario should hang the loop while motors are on"
    assert len(run.resets_us) == 1, run.resets_us
    boots = [t for t, _ in run.messages(protocol.Boot)]
    assert len(boots) == 2, f"expected the power-on Boot and one after the watchdog reset, got {boots}"
    reset_ms = boots[1]
    assert HANG_AT_MS + 0.9 * WDT_MS <= reset_ms <= HANG_AT_MS + 1.1 * WDT_MS + 5.0, (
        f"the watchdog reset came {reset_ms - HANG_AT_MS:.1f} ms after the hang (expected ~{WDT_MS:.0f} ms)")
    for m in on_at_hang:
        # On until the reset (nothing runs to turn it off), off from the reset to the end.
        changes = [c for c in run.duty_changes(m, HANG_AT_MS) if c.t_ms <= reset_ms]
        assert len(changes) == 1 and changes[0].duty == 0.0, (m, changes)
        assert reset_ms - 2.0 <= changes[0].t_ms <= reset_ms, (m, changes)
    for m in range(protocol.MOTOR_COUNT):
        assert all(c.duty == 0.0 for c in run.duty_changes(m, reset_ms)), f"motor {m} ran after the reset"
        assert _duty_at(run, m, RUN_MS) == 0.0
    # The firmware is back: it answers the host after the reset.
    assert [m.nonce for _, m in run.messages(protocol.Pong, reset_ms)] == [7], "no reply after the reset"


def test_the_board_build_never_resets_while_it_plays_and_hears_heartbeats(artifacts):
    run = simavr_glove.run_glove(_script(), RUN_MS, artifacts=artifacts)
    assert len(run.messages(protocol.Boot)) == 1 and run.resets_us == ()
    assert [m.nonce for _, m in run.messages(protocol.Pong)] == [7]
    # The pattern goes on through the whole run: its pulses keep starting on both motor pairs.
    starts = [c.t_ms for m in (0, 1) for c in run.duty_changes(m) if c.duty > 0]
    assert max(starts) > RUN_MS - 1000.0, starts
