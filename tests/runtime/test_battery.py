"""The battery watch (runtime/battery.py) in simulated time: preflight refusal below the warning
voltage, in flight a warning once and a landing at critical, the firmware's low-power state, and
no verdict from a momentary sag."""

from __future__ import annotations

import math

from swarmtouch.runtime.battery import PM_LOW_POWER, BatteryWatch
from swarmtouch.runtime.fleet import DroneType

NAMES = ("cf1", "cf2")


def watch(**type_fields) -> BatteryWatch:
    return BatteryWatch(NAMES, [DroneType(**type_fields)] * 2)


def test_preflight_refuses_a_drone_below_its_warning_voltage_naming_it():
    problems = watch().preflight([4.1, 3.75])
    assert problems == ["battery low: cf2 3.75 V (warning 3.80 V); charge or swap the batteries, then run again"]
    assert watch().preflight([4.1, 3.95]) == []
    assert watch().preflight([4.1, math.nan]) == [] and watch().unread([4.1, math.nan]) == ["cf2"]


def test_in_flight_warns_once_then_lands_at_critical():
    w = watch(battery_flight_sag_v=0.3, battery_hold_s=1.0)   # in flight: warning 3.5 V, critical 3.4 V
    actions = []
    v = 3.7
    for k in range(400):                                      # 40 s at 10 Hz, draining 10 mV/s
        t = k * 0.1
        v = 3.7 - 0.01 * t
        actions += [(t, a) for a in w.step(t, [3.9, v])]
    kinds = [(a.kind, a.index) for _, a in actions]
    assert kinds == [("warn", 1), ("land", 1)]
    t_warn, t_land = actions[0][0], actions[1][0]
    assert 21.0 <= t_warn <= 21.2 and 31.0 <= t_land <= 31.2   # 1 s after crossing 3.5 V and 3.4 V
    assert "battery of cf2 critical" in actions[1][1].text and "below critical 3.40 V for 1 s" in actions[1][1].text
    assert w.min_v[1] < 3.31 and w.min_v[0] == 3.9


def test_a_momentary_sag_is_no_verdict():
    w = watch(battery_flight_sag_v=0.0, battery_hold_s=1.0)
    out = []
    for k in range(100):
        v = 3.5 if k % 5 == 0 else 3.9   # a 0.1 s dip every 0.5 s
        out += w.step(k * 0.1, [3.9, v])
    assert out == []


def test_the_firmwares_low_power_state_lands_at_once():
    w = watch()
    actions = w.step(0.0, [3.9, 3.9], [0, PM_LOW_POWER])
    assert [(a.kind, a.index) for a in actions] == [("land", 1)]
    assert "low power (pm.state 3)" in actions[0].text
    assert w.step(0.1, [3.9, 3.9], [0, PM_LOW_POWER]) == []   # once


def test_grounded_drones_are_recorded_not_judged():
    w = watch(battery_flight_sag_v=0.0, battery_hold_s=0.0)
    assert w.step(0.0, [3.0, 3.0], active=[False, False]) == []
    assert w.min_v == [3.0, 3.0]
