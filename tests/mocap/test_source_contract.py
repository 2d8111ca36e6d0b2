"""The shared source machinery: newest-frame semantics, counters, listeners, waiting."""

from __future__ import annotations

import threading

import pytest

from swarmtouch.mocap import BodyPose, MocapFrame, MocapSource


class HandFedSource(MocapSource):
    """A source the test feeds by hand, to check the base class alone."""

    kind = "hand-fed"

    def _connect(self) -> None:
        pass

    def _receive(self, stop: threading.Event) -> None:
        stop.wait()

    def _disconnect(self) -> None:
        pass


def frame(number: int, hand_tracked: bool = True, with_drone: bool = True) -> MocapFrame:
    bodies = {"hand": BodyPose((0.0, 0.0, 1.0), tracking_valid=hand_tracked)}
    if with_drone:
        bodies["cf1"] = BodyPose((1.0, 0.0, 0.5))
    return MocapFrame(number, number / 100.0, bodies)


@pytest.fixture
def source():
    clock = iter(float(i) for i in range(10_000))
    src = HandFedSource(clock=lambda: next(clock)).start()
    yield src
    src.close()


def test_latest_is_the_newest_frame_with_its_arrival_time(source):
    source._publish(frame(1))
    source._publish(frame(2))
    received = source.latest()
    assert received.frame.frame_number == 2 and received.arrival_s == 1.0


def test_gaps_count_as_dropped_and_old_frames_are_discarded(source):
    for n in (1, 2, 5, 4, 6):
        source._publish(frame(n))
    stats = source.stats()
    assert stats.frames_dropped == 2 and stats.frames_out_of_order == 1 and stats.frames_received == 4
    assert source.latest().frame.frame_number == 6


def test_numbering_that_starts_over_is_taken_as_a_restart(source):
    for n in (100, 101, 1, 2, 3, 4):
        source._publish(frame(n))
    stats = source.stats()
    assert stats.stream_restarts == 1 and source.latest().frame.frame_number == 4


def test_tracking_losses_count_frames_and_events_per_body(source):
    source._publish(frame(1))
    source._publish(frame(2, hand_tracked=False))
    source._publish(frame(3, hand_tracked=False, with_drone=False))
    source._publish(frame(4))
    stats = source.stats()
    assert stats.tracking_lost_frames == {"hand": 2, "cf1": 1}
    assert stats.tracking_lost_events == {"hand": 1, "cf1": 1}


def test_a_raising_listener_is_counted_and_does_not_stop_others(source):
    seen = []

    def broken(frame, arrival_s):
        raise RuntimeError("listener bug")

    source.add_listener(broken)
    source.add_listener(lambda f, a: seen.append(f.frame_number))
    source._publish(frame(1))
    source._publish(frame(2))
    assert seen == [1, 2] and source.stats().listener_errors == 2
    source.remove_listener(broken)
    source._publish(frame(3))
    assert source.stats().listener_errors == 2


def test_wait_for_frame_returns_the_next_frame_or_none_on_timeout(source):
    assert source.wait_for_frame(0.01) is None
    threading.Timer(0.05, lambda: source._publish(frame(7))).start()
    received = source.wait_for_frame(2.0)
    assert received is not None and received.frame.frame_number == 7
    assert source.wait_for_frame(0.01) is None


def test_frame_helpers_name_untracked_bodies():
    f = frame(1, hand_tracked=False)
    assert f.tracked("hand") is None and f.tracked("cf1") is not None
    assert f.untracked(["hand", "cf1", "cf9"]) == ["hand", "cf9"]
