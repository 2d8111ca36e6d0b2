"""The glove's supply in a flight (issue 15): a low supply is a warning in events.jsonl."""

from __future__ import annotations

from tests.runtime.runtime_testkit import QUICK_FLIGHT, QUICK_LINK, after_guidance_starts, demo

#: Guidance [s]: the supply drops 0.5 s into it; the rest shows the flight goes on to its plan's end.
GUIDANCE_S = 3.0
#: The link asks for the glove's Status this often while idle (the config's default is 5 s, which
#: a 3 s guidance may fall between) [ms].
SUPPLY_CHECK_PERIOD_MS = 500


def test_a_low_glove_supply_is_logged_in_the_events_and_the_flight_goes_on(tmp_path):
    run = demo(tmp_path, guidance_s=GUIDANCE_S, flight=QUICK_FLIGHT, swarm_link=QUICK_LINK,
               glove_link={"supply_check_period_ms": SUPPLY_CHECK_PERIOD_MS},
               actions=after_guidance_starts(0.5, lambda runtime, world: world.command("glove-supply 4120")))
    low = run.run.events_of("glove_supply_low")
    assert [(e["supply_mv"], e["threshold_mv"]) for e in low] == [(4120, 4500)], low
    assert run.summary()["phases"][-1] == "done" and run.summary()["guidance_s"] > GUIDANCE_S - 1.0
