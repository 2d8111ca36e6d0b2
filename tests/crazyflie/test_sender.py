"""The per-drone sender: never blocks the caller, coalesces stale stream packets, keeps order."""

from __future__ import annotations

import threading
import time

from swarmtouch.links.crazyflie.sender import DroneSender, SendWorker, worker_key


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
    sender = DroneSender(SendWorker("test"))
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
    sender = DroneSender(SendWorker("test"))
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
    sender = DroneSender(SendWorker("test"))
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
    sender = DroneSender(SendWorker("test"))

    def broken() -> None:
        raise OSError("radio unplugged")

    sender.post_command("bad", broken)
    sender.post_command("good", lambda: log.append("good"))
    assert sender.flush(2.0)
    assert log == ["good"] and sender.errors == 1 and "radio unplugged" in sender.last_error
    sender.close()


def test_a_stuck_radio_link_does_not_delay_a_drone_on_another_worker():
    log: list[str] = []
    release, make = blocking_first_send(log)
    stuck, healthy = DroneSender(SendWorker("radio0")), DroneSender(SendWorker("radio1"))
    stuck.post_stream("setpoint", make("stuck", block=True))
    healthy.post_stream("setpoint", make("healthy"))
    assert healthy.flush(0.5)
    assert log == ["healthy"]
    release.set()
    assert stuck.flush(2.0)


def test_udp_drones_share_one_worker_and_are_served_in_turn():
    assert worker_key("udp://127.0.0.1:19850", 0) == worker_key("udp://127.0.0.1:19851", 1)
    assert worker_key("radio://0/80/2M/E7E7E7E701", 0) != worker_key("radio://0/80/2M/E7E7E7E702", 1)
    log: list[str] = []
    release, make = blocking_first_send(log)
    worker = SendWorker("udp")
    a, b = DroneSender(worker), DroneSender(worker)
    a.post_command("block", make("a-block", block=True))
    for k in range(3):
        a.post_command("cmd", make(f"a{k}"))
        b.post_command("cmd", make(f"b{k}"))
    release.set()
    assert a.flush(2.0) and b.flush(2.0)
    assert log.index("b0") < log.index("a1") and log.index("b1") < log.index("a2")
