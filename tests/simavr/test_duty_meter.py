"""The harness's duty meter on waveforms whose duty and edges are known (no simulation).

simavr reports pin levels, not duties; these tests pin down how edges become duty segments,
including the odd periods simavr produces when the firmware reconfigures a timer mid-period.
"""

from __future__ import annotations

import pytest

from swarmtouch_sim.simavr_glove import replay_edges

PERIOD = 16384  # fast PWM, 8 bit, clk/64 at 16 MHz: 1.024 ms
HIGH_128 = 129 * 64  # analogWrite(128): OCR + 1 timer ticks high
HIGH_170 = 171 * 64


def pwm(first_rise: int, high: int, periods: int, period: int = PERIOD) -> list[tuple[int, int, int]]:
    """Edges (motor 0) of ``periods`` whole PWM periods starting with a rise at ``first_rise``."""
    edges = []
    for k in range(periods):
        rise = first_rise + k * period
        edges += [(0, rise, 1), (0, rise + high, 0)]
    return edges


@pytest.fixture
def segments(artifacts):
    """Run the meter on edges; return (start cycle, duty) per segment of motor 0."""

    def measure(edges, end_cycle):
        measured = replay_edges(edges, pin_count=1, harness=artifacts.harness, end_cycle=end_cycle)[0]
        return [(round(s.start_us * 16), round(s.duty, 2)) for s in measured]

    return measure


def duty(high: int, period: int = PERIOD) -> float:
    return round(255 * high / period, 2)


def test_pwm_from_off_starts_at_its_first_rise_with_high_time_over_period(segments):
    edges = pwm(100_000, HIGH_128, 20)
    last_rise = 100_000 + 19 * PERIOD
    edges[-1] = (0, last_rise + 1000, 0)  # the firmware cuts the last pulse short
    assert segments(edges, last_rise + 200_000) == [(0, 0.0), (100_000, duty(HIGH_128)), (last_rise + 1000, 0.0)]


def test_pwm_stopped_in_its_low_phase_ends_where_the_next_rise_was_due(segments):
    edges = pwm(100_000, HIGH_128, 20)
    assert segments(edges, 2_000_000)[-1] == (100_000 + 20 * PERIOD, 0.0)


def test_duty_change_is_reported_at_the_first_period_with_the_new_high_time(segments):
    edges = pwm(100_000, HIGH_128, 10) + pwm(100_000 + 10 * PERIOD, HIGH_170, 10)
    assert segments(edges, 2_000_000)[1:3] == [(100_000, duty(HIGH_128)), (100_000 + 10 * PERIOD, duty(HIGH_170))]


def test_constant_high_is_full_duty_and_pwm_after_it_starts_at_the_fall(segments):
    kick_end = 100_000 + 20 * 16_000  # 20 ms at 255, then PWM whose first rise is the next period
    edges = [(0, 100_000, 1), (0, kick_end, 0)] + pwm(kick_end + 5000, HIGH_128, 10)
    assert segments(edges, 2_000_000)[1:3] == [(100_000, 255.0), (kick_end, duty(HIGH_128))]


def test_odd_first_period_from_a_mid_period_timer_write_belongs_to_the_new_duty(segments):
    # simavr: the pin rises at the OCR write and stays high until the compare match one period on
    write = 100_000
    next_bottom = write + 7000
    edges = [(0, write, 1), (0, next_bottom + HIGH_170, 0)] + pwm(next_bottom + PERIOD, HIGH_170, 10)
    assert segments(edges, 2_000_000)[1] == (write, duty(HIGH_170))


def test_a_lone_glitch_period_does_not_split_a_steady_segment(segments):
    edges = pwm(100_000, HIGH_128, 10)
    glitch_rise = 100_000 + 10 * PERIOD
    edges += [(0, glitch_rise, 1), (0, glitch_rise + 300, 0)]
    edges += pwm(glitch_rise + PERIOD, HIGH_128, 10)
    assert segments(edges, glitch_rise + 11 * PERIOD) == [(0, 0.0), (100_000, duty(HIGH_128))]


def test_turn_off_spike_ends_the_segment_at_the_spike(segments):
    # simavr: clearing the COM bits mid-period can raise the pin for a few us before PORT drives it low
    edges = pwm(100_000, HIGH_128, 10)
    spike = 100_000 + 10 * PERIOD - 300
    edges += [(0, spike, 1), (0, spike + 90, 0)]
    assert segments(edges, 2_000_000)[-1] == (spike + 90, 0.0)


def test_constant_level_at_the_end_of_the_recording_is_reported(segments):
    assert segments([(0, 100_000, 1)], 100_000 + 3000 * 16) == [(0, 0.0), (100_000, 255.0)]
