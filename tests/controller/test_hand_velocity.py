"""Hand velocity from real and synthetic motion-capture streams: jitter, noise, repeats, gaps, loss."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import butter, filtfilt

from swarmtouch.controller.hand_velocity import HandPose, HandVelocityEstimator, HandVelocityParams, yaw_from_quaternion

from tests.controller.support import TICK_S, jittery_stamps, recorded_streams


def estimate(stamps, positions, params=HandVelocityParams(), with_stamps=True):
    """Feed one frame per call (at its own time); return the velocity after each."""
    est = HandVelocityEstimator(params)
    return np.array([est.update(t, HandPose(p, stamp_s=t if with_stamps else None)).vel_mps
                     for t, p in zip(stamps, positions)])


def zero_phase_reference(stream):
    """Offline reference velocity: central differences on the true stamps, zero-phase 5 Hz low-pass."""
    raw = np.gradient(stream.pos_m, stream.stamp_s, axis=0)
    b, a = butter(2, 5.0 / 30.0)
    return filtfilt(b, a, raw, axis=0)


def best_lag(estimate_mps, reference_mps, max_lag=10):
    """Frame lag that best aligns the causal estimate with the reference, and the RMS error there."""
    errors = []
    for lag in range(max_lag):
        e = estimate_mps[lag:] - reference_mps[:len(reference_mps) - lag]
        errors.append(math.sqrt((e * e).sum(axis=1).mean()))
    lag = int(np.argmin(errors))
    return lag, errors[lag]


def test_constant_velocity_is_estimated_exactly_despite_jittery_stamps():
    stamps = jittery_stamps(3.0, jitter_s=0.002, seed=4)
    vel = np.array([0.8, -0.3, 0.1])
    v = estimate(stamps, stamps[:, None] * vel)
    np.testing.assert_allclose(v[-1], vel, atol=1e-6)


def test_velocity_delay_matches_the_documented_value():
    params = HandVelocityParams()
    stamps = jittery_stamps(3.0, seed=5)
    accel = 1.0
    moving = np.clip(stamps - 0.5, 0.0, None)
    pos = np.stack([0.5 * accel * moving ** 2, np.zeros_like(stamps), np.zeros_like(stamps)], axis=1)
    v = estimate(stamps, pos, params)
    # Under constant acceleration the estimate trails the true velocity by a fixed time: the delay.
    late = stamps > 2.0
    lag_s = float(np.mean((accel * moving[late] - v[late, 0]) / accel))
    assert params.delay_s == pytest.approx(0.045, abs=1e-3)
    assert 0.75 * params.delay_s < lag_s < 1.1 * params.delay_s


@pytest.mark.parametrize("stream", recorded_streams(), ids=lambda s: s.name)
def test_recorded_trajectory_velocity_tracks_a_zero_phase_reference(stream):
    v = estimate(stream.stamp_s, stream.pos_m)
    reference = zero_phase_reference(stream)
    lag, rms_error = best_lag(v, reference)
    rms_speed = math.sqrt((reference ** 2).sum(axis=1).mean())
    assert 1 <= lag <= 4, "a causal filter lags, by about 40 ms (2-3 frames at 60 Hz)"
    assert rms_error < 0.05 * rms_speed
    assert np.linalg.norm(v, axis=1).max() < 1.1 * np.linalg.norm(reference, axis=1).max()


@pytest.mark.parametrize("stream", recorded_streams(), ids=lambda s: s.name)
def test_repeated_frames_of_a_60hz_stream_read_at_80hz_change_nothing(stream):
    once = HandVelocityEstimator()
    by_frame = {float(t): once.update(t, HandPose(p, stamp_s=t)).vel_mps for t, p in zip(stream.stamp_s, stream.pos_m)}
    for with_stamps in (True, False):
        est = HandVelocityEstimator()
        cursor, compared = -1, 0
        for k in range(int(stream.duration_s / TICK_S)):
            t = k * TICK_S
            while cursor + 1 < len(stream.stamp_s) and stream.stamp_s[cursor + 1] <= t:
                cursor += 1
            if cursor < 0:
                continue
            stamp = float(stream.stamp_s[cursor])
            out = est.update(t, HandPose(stream.pos_m[cursor], stamp_s=stamp if with_stamps else None))
            if out.new_frame and with_stamps:
                np.testing.assert_array_equal(out.vel_mps, by_frame[stamp])
                compared += 1
            assert out.tracked
        if with_stamps:
            assert compared >= len(stream.stamp_s) - 2, "an 80 Hz reader sees every 60 Hz frame"


def test_without_stamps_the_repeats_are_recognised_by_their_coordinates():
    stream = recorded_streams()[2]
    reference = zero_phase_reference(stream)
    est = HandVelocityEstimator()
    cursor, errors, new = -1, [], 0
    for k in range(int(stream.duration_s / TICK_S)):
        t = k * TICK_S
        while cursor + 1 < len(stream.stamp_s) and stream.stamp_s[cursor + 1] <= t:
            cursor += 1
        out = est.update(t, HandPose(stream.pos_m[cursor]))
        new += out.new_frame
        if k > 40:
            errors.append(np.linalg.norm(out.vel_mps - reference[max(cursor - 3, 0)]))
    assert new < 0.8 * stream.duration_s / TICK_S, "repeats are not fused"
    # Arrival times quantised to the 12.5 ms tick blur the estimate, but it stays usable.
    assert np.sqrt(np.mean(np.square(errors))) < 0.1 * np.sqrt((reference ** 2).sum(axis=1).mean())


def test_missing_frames_barely_change_the_estimate():
    stream = recorded_streams()[2]
    full = estimate(stream.stamp_s, stream.pos_m)
    keep = np.random.default_rng(7).random(len(stream.stamp_s)) > 0.3
    keep[0] = True
    gappy = estimate(stream.stamp_s[keep], stream.pos_m[keep])
    diff = gappy - full[keep]
    rms_speed = math.sqrt((full ** 2).sum(axis=1).mean())
    assert math.sqrt((diff ** 2).sum(axis=1).mean()) < 0.05 * rms_speed


def test_a_lost_hand_found_again_gives_no_velocity_spike():
    stream = recorded_streams()[2]
    reference = zero_phase_reference(stream)
    lost = (stream.stamp_s > 4.0) & (stream.stamp_s < 5.0)
    est = HandVelocityEstimator()
    ticks = []
    cursor = -1
    kept = np.flatnonzero(~lost)
    for k in range(int(stream.duration_s / TICK_S)):
        t = k * TICK_S
        while cursor + 1 < len(kept) and stream.stamp_s[kept[cursor + 1]] <= t:
            cursor += 1
        i = kept[cursor]
        ticks.append((t, est.update(t, HandPose(stream.pos_m[i], stamp_s=float(stream.stamp_s[i])))))
    during = [out for t, out in ticks if 4.25 < t < 5.0]
    assert during and all(not out.tracked and not out.vel_mps.any() for out in during), "lost: zero velocity"
    found = [out for t, out in ticks if 5.0 <= t < 6.0]
    first = next(out for out in found if out.new_frame)
    assert first.tracked and first.restarted
    true_max = np.linalg.norm(reference[(stream.stamp_s > 5.0) & (stream.stamp_s < 6.0)], axis=1).max()
    assert max(np.linalg.norm(out.vel_mps) for out in found) < 1.15 * true_max + 0.02


def test_a_short_dropout_coasts_on_the_last_velocity():
    stamps = jittery_stamps(2.0, seed=2)
    vel = np.array([0.5, 0.0, 0.0])
    est = HandVelocityEstimator()
    for t in stamps[stamps < 1.0]:
        out = est.update(t, HandPose(t * vel, stamp_s=t))
    out = est.update(1.1, None)
    assert out.tracked and out.vel_mps[0] == pytest.approx(0.5, abs=1e-3)
    assert out.predicted_pos_m[0] == pytest.approx(out.pos_m[0] + 0.5 * HandVelocityParams().max_extrapolation_s, abs=1e-3)
    resumed = est.update(1.15, HandPose(1.15 * vel, stamp_s=1.15))
    assert resumed.new_frame and not resumed.restarted
    assert resumed.vel_mps[0] == pytest.approx(0.5, abs=1e-3)


def test_a_jump_is_rejected_and_a_persistent_one_reacquired():
    stamps = jittery_stamps(2.0, seed=3)
    est = HandVelocityEstimator()
    for t in stamps[:60]:
        est.update(t, HandPose((0.2 * t, 0.0, 1.0), stamp_s=t))
    t = stamps[60]
    out = est.update(t, HandPose((0.2 * t + 0.5, 0.0, 1.0), stamp_s=t))
    assert out.rejected_frame and not out.new_frame
    assert out.vel_mps[0] == pytest.approx(0.2, abs=1e-3)
    for i in (61, 62):
        out = est.update(stamps[i], HandPose((0.2 * stamps[i] + 0.5, 0.0, 1.0), stamp_s=stamps[i]))
        if i == 61:
            assert out.rejected_frame
    assert out.restarted and out.pos_m[0] == pytest.approx(0.2 * stamps[62] + 0.5)
    assert np.linalg.norm(out.vel_mps) < 0.01, "restarted at rest: no spike from the jump"


@pytest.mark.parametrize("bad", [(math.nan, 0.0, 1.0), (0.0, math.inf, 1.0), ("x", 0.0, 1.0), (0.0, 1.0)])
def test_a_malformed_frame_is_rejected_and_ignored(bad):
    est = HandVelocityEstimator()
    est.update(0.0, HandPose((0.0, 0.0, 1.0), stamp_s=0.0))
    est.update(0.02, HandPose((0.01, 0.0, 1.0), stamp_s=0.02))
    before = est.update(0.03, None)
    out = est.update(0.04, HandPose(bad, stamp_s=0.04))
    assert out.rejected_frame and not out.new_frame
    np.testing.assert_array_equal(out.vel_mps, before.vel_mps)
    assert np.isfinite(out.pos_m).all()


def test_an_out_of_order_frame_is_rejected():
    est = HandVelocityEstimator()
    est.update(0.0, HandPose((0.0, 0.0, 1.0), stamp_s=1.0))
    est.update(0.02, HandPose((0.01, 0.0, 1.0), stamp_s=1.02))
    out = est.update(0.04, HandPose((0.02, 0.0, 1.0), stamp_s=1.01))
    assert out.rejected_frame and not out.new_frame


def test_a_still_hand_without_stamps_stays_tracked():
    est = HandVelocityEstimator()
    for k in range(200):
        out = est.update(k * TICK_S, HandPose((0.3, 0.2, 1.1)))
    assert out.tracked
    assert np.linalg.norm(out.vel_mps) < 1e-9


def test_no_frame_at_all_means_not_tracked_and_unknown_position():
    out = HandVelocityEstimator().update(0.0, None)
    assert not out.tracked and np.isnan(out.pos_m).all() and not out.vel_mps.any()
    assert out.since_frame_s == math.inf


def test_yaw_comes_from_the_quaternion():
    half = math.radians(30.0) / 2.0
    assert yaw_from_quaternion((0.0, 0.0, math.sin(half), math.cos(half))) == pytest.approx(math.radians(30.0))
    est = HandVelocityEstimator()
    out = est.update(0.0, HandPose((0.0, 0.0, 1.0), (0.0, 0.0, math.sin(half), math.cos(half)), 0.0))
    assert out.yaw_rad == pytest.approx(math.radians(30.0))


@pytest.mark.parametrize("field, value, message", [
    ("bandwidth_hz", 0.0, "bandwidth_hz: must be > 0"),
    ("lost_after_s", -1.0, "lost_after_s: must be > 0"),
    ("reacquire_after_frames", 0, "reacquire_after_frames: must be >= 1"),
    ("gate_margin_m", math.nan, "gate_margin_m: must be a finite number"),
])
def test_hand_params_reject_bad_values_naming_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        HandVelocityParams(**{field: value})
