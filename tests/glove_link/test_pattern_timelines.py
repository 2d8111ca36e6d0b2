"""Every built-in pattern, sent by the host through real pyserial or real digi-xbee, produces
exactly the motor timeline of the spec in the glove's firmware (stepped clock: exact to the ms)."""

from __future__ import annotations

import pytest

from swarmtouch import protocol
from swarmtouch.links.glove.commands import Outcome

from tests.glove_link.glove_helpers import expected_timeline, run_fed, serial_settings, timeline, wait_until, xbee_settings

PATTERNS = sorted(protocol.BUILTIN_PATTERNS)
TRANSPORTS = ["serial", "xbee-api1", "xbee-api2"]


def settings_for(transport: str, glove, make_xbee) -> dict:
    if transport == "serial":
        return serial_settings(glove.port)
    return xbee_settings(make_xbee(glove, api_mode=int(transport[-1])))


def pattern_length_ms(steps) -> int:
    return sum(s.duration_ms + s.gap_ms for s in steps)


@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("name", PATTERNS)
def test_builtin_pattern_plays_the_spec_timeline(name, transport, stepped_glove, make_xbee, make_link):
    link = make_link(settings_for(transport, stepped_glove, make_xbee))
    mark = stepped_glove.mark()
    t0 = stepped_glove.now_ms()  # the clock stands still until advance(): Play is processed at t0
    result = link.play(name, repeat=1).wait(5.0)
    assert result is not None and result.outcome is Outcome.ACKED, result
    steps = protocol.BUILTIN_PATTERNS[name].steps
    run_fed(link, stepped_glove, pattern_length_ms(steps) + 100)
    assert timeline(stepped_glove.motor_events(mark)) == expected_timeline(steps, t0)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_pattern_repeats_and_reports_started_then_finished(transport, stepped_glove, make_xbee, make_link):
    events = []
    link = make_link(settings_for(transport, stepped_glove, make_xbee), on_event=events.append)
    mark = stepped_glove.mark()
    t0 = stepped_glove.now_ms()
    steps = protocol.BUILTIN_PATTERNS["CI"].steps
    assert link.play("CI", repeat=2).wait(5.0).ok
    run_fed(link, stepped_glove, 2 * pattern_length_ms(steps) + 100)
    wait_until(lambda: len(events) >= 2, what="the FINISHED event")
    assert timeline(stepped_glove.motor_events(mark)) == expected_timeline(steps + steps, t0)
    kinds = [(e.kind, e.pattern, e.uptime_ms) for e in events]
    assert kinds == [(protocol.EventKind.STARTED, protocol.PatternId.CI, t0),
                     (protocol.EventKind.FINISHED, protocol.PatternId.CI, t0 + 2 * pattern_length_ms(steps))]
