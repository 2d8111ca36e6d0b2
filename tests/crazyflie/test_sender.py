"""The per-drone sender: never blocks the caller, coalesces stale stream packets, keeps order."""

from __future__ import annotations

import threading
import time

from swarmtouch.links.crazyflie.sender import DroneSender


def blocking_first_send(log: list[str]) -> tuple[threading.Event, callable]:
    release = threading.Event()

    def make(label: str, block: bool = False):
        def send() -> None:
            if block:
                release.wait(2.0)
            log.append(label)
        return send
    return release, make


def test_posting_never_waits_for_a_stuck_link_and_stale_setpoints_are_replaced():
    log: list[str] = []
    release, make = blocking_first_send(log)
    sender = DroneSender("test")
    sender.post_stream("setpoint", make("sp0", block=True))
    time.sleep(0.05)  # sp0 is now being sent and stuck
    start = time.monotonic()
    for k in range(1, 6):
        sender.post_stream("setpoint", make(f"sp{k}"))
        sender.post_stream("extpos", make(f"ext{k}"))
    assert time.monotonic() - start < 0.05
    release.set()
    assert sender.flush(2.0)
    assert log == ["sp0", "sp5", "ext5"]
    assert sender.superseded["setpoint"] == 4 and sender.superseded["extpos"] == 4
    sender.close()


def test_commands_are_never_dropped_and_keep_their_place_in_the_stream():
    log: list[str] = []
    release, make = blocking_first_send(log)
    sender = DroneSender("test")
    sender.post_command("block", make("block", block=True))
    sender.post_stream("setpoint", make("sp1"))
    sender.post_command("notify_stop", make("notify"))
    sender.post_stream("setpoint", make("sp2"))
    sender.post_command("land", make("land"))
    release.set()
    assert sender.flush(2.0)
    assert log == ["block", "sp1", "notify", "sp2", "land"]
    sender.close()


def test_urgent_packets_discard_the_backlog_and_go_next():
    log: list[str] = []
    release, make = blocking_first_send(log)
    sender = DroneSender("test")
    sender.post_command("block", make("block", block=True))
    time.sleep(0.05)
    sender.post_command("land", make("land"))
    sender.post_stream("setpoint", make("sp"))
    sender.post_urgent("emergency_stop", make("stop"))
    release.set()
    assert sender.flush(2.0)
    assert log == ["block", "stop"]
    sender.close()


def test_a_failing_send_is_counted_and_the_worker_carries_on():
    log: list[str] = []
    sender = DroneSender("test")

    def broken() -> None:
        raise OSError("radio unplugged")

    sender.post_command("bad", broken)
    sender.post_command("good", lambda: log.append("good"))
    assert sender.flush(2.0)
    assert log == ["good"] and sender.errors == 1 and "radio unplugged" in sender.last_error
    sender.close()
