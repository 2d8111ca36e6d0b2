"""The one signal helper (swarmtouch.signals.Interrupts): counts Ctrl-C and SIGTERM inside its
block, and puts the previous handlers back on leaving it, also by an exception."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from swarmtouch.signals import Interrupts


def _send(signum: int, interrupts: Interrupts, count: int) -> None:
    os.kill(os.getpid(), signum)
    # The handler runs in the main thread at its next bytecode; wait for it without a timed assert.
    for _ in range(1000):
        if interrupts.count >= count:
            return
        interrupts.event.wait(0.01)
    raise AssertionError(f"signal {signum} was not handled")


@pytest.fixture
def own_handlers():
    """Known handlers before each test (restored after, whatever the test did)."""
    def mine(*_):
        raise AssertionError("the test's own handler ran inside the block")

    saved = {s: signal.signal(s, mine) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield mine
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)


def test_the_previous_handlers_come_back(own_handlers):
    with Interrupts() as interrupts:
        assert interrupts.installed
        assert signal.getsignal(signal.SIGINT) is not own_handlers
        assert signal.getsignal(signal.SIGTERM) is not own_handlers
    assert not interrupts.installed
    assert signal.getsignal(signal.SIGINT) is own_handlers and signal.getsignal(signal.SIGTERM) is own_handlers


def test_the_previous_handlers_come_back_after_an_error(own_handlers):
    with pytest.raises(RuntimeError, match="boom"):
        with Interrupts():
            raise RuntimeError("boom")
    assert signal.getsignal(signal.SIGINT) is own_handlers and signal.getsignal(signal.SIGTERM) is own_handlers


def test_a_second_press_is_counted_and_reported(own_handlers):
    seen = []
    with Interrupts(lambda count, name: seen.append((count, name))) as interrupts:
        _send(signal.SIGINT, interrupts, 1)
        assert interrupts.event.is_set() and interrupts.count == 1
        _send(signal.SIGINT, interrupts, 2)
    assert seen == [(1, "SIGINT"), (2, "SIGINT")] and interrupts.last == "SIGINT"


def test_sigterm_is_a_stop_too_and_sets_the_given_event(own_handlers):
    event = threading.Event()
    with Interrupts(event=event) as interrupts:
        _send(signal.SIGTERM, interrupts, 1)
    assert event.is_set() and interrupts.last == "SIGTERM" and interrupts.count == 1


def test_outside_the_main_thread_nothing_is_installed(own_handlers):
    result = {}

    def worker():
        with Interrupts() as interrupts:
            result["installed"] = interrupts.installed
            result["handler"] = signal.getsignal(signal.SIGINT)

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join(10.0)
    assert result == {"installed": False, "handler": own_handlers}
