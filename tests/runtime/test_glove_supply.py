"""The glove's supply in a flight (issue 15): a low supply is a warning in events.jsonl."""

from __future__ import annotations

from tests.runtime.runtime_testkit import QUICK_FLIGHT, after_guidance_starts, demo


def test_a_low_glove_supply_is_logged_in_the_events_and_the_flight_goes_on(tmp_path):
    run = demo(tmp_path, guidance_s=8.0, flight=QUICK_FLIGHT,
               actions=after_guidance_starts(0.5, lambda runtime, world: world.command("glove-supply 4120")))
    low = run.run.events_of("glove_supply_low")
    assert [(e["supply_mv"], e["threshold_mv"]) for e in low] == [(4120, 4500)], low
    assert run.summary()["phases"][-1] == "done" and run.summary()["guidance_s"] > 7.0
