"""Replay of the three recorded hand trajectories, stepped and in real time, and bad files."""

from __future__ import annotations

import time

import pytest
from tests.mocap.mocap_testkit import wait_until

from swarmtouch.mocap import MocapConfigError, create_source, parse_source_config
from swarmtouch.mocap.recording import RecordingError, load_recording
from swarmtouch_sim.data import hand_trajectory_paths

HAND_FILES = [pytest.param(str(p), id=p.stem.split("-2018")[0]) for p in hand_trajectory_paths()]


def replay(path: str, **settings):
    return create_source(parse_source_config({"type": "replay", "path": path, "stepped": True, **settings})).start()


@pytest.mark.parametrize("path", HAND_FILES)
def test_stepped_replay_plays_every_recorded_sample_in_order(path):
    recording = load_recording(path, body="glove")
    source = replay(path, body="glove")
    frames = []
    source.add_listener(lambda frame, _: frames.append(frame))
    assert source.advance_to(recording.duration_s / 2) == pytest.approx(len(recording.times_s) / 2, abs=2)
    source.advance_to(recording.duration_s + 1.0)
    assert source.finished and len(frames) == len(recording.times_s)
    track = recording.bodies["glove"]
    for i in (0, len(frames) // 3, len(frames) - 1):
        assert frames[i].frame_number == i
        assert frames[i].timestamp_s == pytest.approx(recording.times_s[i])
        assert frames[i].tracked("glove").pos_m == pytest.approx(tuple(track.pos_m[i]))
    stats = source.stats()
    assert stats.frames_received == len(frames) and stats.frames_dropped == 0
    assert stats.tracking_lost_frames == {"glove": 0}


@pytest.mark.parametrize("path", HAND_FILES)
def test_replay_at_double_speed_with_offset_and_loop(path):
    recording = load_recording(path)
    source = replay(path, speed=2.0, loop=True, offset_m=[1.0, 0.0, -0.5])
    samples = len(recording.times_s)
    lap_s = recording.duration_s * samples / (samples - 1) / 2.0  # a lap ends one sample period after the last
    source.advance_to(2 * lap_s - 1e-9)
    frame = source.latest().frame
    assert not source.finished
    assert frame.frame_number == 2 * samples - 1
    first = recording.bodies["hand"].pos_m[-1]
    assert frame.tracked("hand").pos_m == pytest.approx((first[0] + 1.0, first[1], first[2] - 0.5))
    assert source.stats().stream_restarts == 0


def test_resampled_replay_runs_at_the_asked_rate():
    path = str(hand_trajectory_paths()[2])
    recording = load_recording(path)
    source = replay(path, rate_hz=80.0)
    assert source.advance_to(1.0) == 81
    assert source.latest().frame.timestamp_s == pytest.approx(1.0)
    source.advance_to(recording.duration_s + 1.0)
    assert source.finished and source.stats().frames_received == int(recording.duration_s * 80.0) + 1


def test_real_time_replay_paces_frames_by_the_clock():
    path = str(hand_trajectory_paths()[2])  # 10 s recording, played 20x: about half a second
    recording = load_recording(path)
    source = create_source(parse_source_config({"type": "replay", "path": path, "speed": 20.0})).start()
    started = time.monotonic()
    try:
        assert wait_until(lambda: source.finished, timeout_s=10.0)
        elapsed = time.monotonic() - started
        assert elapsed >= recording.duration_s / 20.0 * 0.9
        assert source.stats().frames_received == len(recording.times_s)
    finally:
        source.close()


def test_synthetic_sweep_source_steps_in_lockstep():
    source = create_source(
        parse_source_config({"type": "synthetic", "hand": "sweep", "peak_speed_mps": 1.5, "rate_hz": 80.0, "stepped": True})
    ).start()
    assert source.latest() is None
    assert source.advance_to(0.5) == 41
    assert source.latest().frame.tracked("hand").pos_m == (0.0, 0.5, 1.0)  # still in the initial hold


def test_malformed_recordings_are_refused_with_file_and_line(tmp_path):
    bad_header = tmp_path / "header.csv"
    bad_header.write_text("time,x,y,z\n0,1,2,3\n")
    with pytest.raises(RecordingError, match="not a recording format"):
        load_recording(bad_header)
    with pytest.raises(RecordingError, match=r"line 1 must be the header t_s,x_m"):
        load_recording(bad_header, format="hand_csv")
    backwards = tmp_path / "backwards.csv"
    backwards.write_text("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n0.0,0,0,1,0,0,0,1\n0.1,0,0,1,0,0,0,1\n0.05,0,0,1,0,0,0,1\n")
    with pytest.raises(RecordingError, match=r"backwards.csv:4: time 0.05 s does not increase"):
        load_recording(backwards)
    garbage = tmp_path / "garbage.csv"
    garbage.write_text("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n0.0,0,0,1,0,0,0,1\n0.1,0,zero,1,0,0,0,1\n")
    with pytest.raises(RecordingError, match=r"garbage.csv:3: not a number"):
        load_recording(garbage)
    with pytest.raises(MocapConfigError, match=r"mocap.path: no such file '.*missing.csv'; give the recording's path"):
        parse_source_config({"type": "replay", "path": str(tmp_path / "missing.csv")})


def test_untracked_samples_replay_as_untracked(tmp_path):
    gaps = tmp_path / "gaps.csv"
    gaps.write_text("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n0.0,0,0,1,0,0,0,1\n0.1,,,,,,,\n0.2,0,0,1,0,0,0,1\n")
    source = replay(str(gaps))
    source.advance_to(1.0)
    stats = source.stats()
    assert stats.tracking_lost_frames == {"hand": 1} and stats.tracking_lost_events == {"hand": 1}
