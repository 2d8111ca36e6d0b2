"""Properties of GloveSession under random frame loss and delay, in simulated time (hypothesis)."""

from __future__ import annotations

import heapq
import random

from hypothesis import given, settings
from hypothesis import strategies as st

from tests.glove_link.session_sim import connected, glove_answer
from swarmtouch.links.glove.commands import Outcome
from swarmtouch.links.glove.session_types import LinkState
from swarmtouch.protocol import Play


@settings(max_examples=80, deadline=None)
@given(
    loss_to_glove=st.floats(0.0, 0.7),
    loss_to_host=st.floats(0.0, 0.7),
    delay_s=st.floats(0.001, 0.45),  # up to longer than a reply timeout: late replies
    submits_s=st.lists(st.floats(0.0, 3.0), min_size=1, max_size=10),
    seed=st.integers(0, 2**32 - 1),
)
def test_random_frame_loss_never_leaves_a_command_unfinished_past_its_deadline(
        loss_to_glove, loss_to_host, delay_s, submits_s, seed):
    """Every command ends (acked, timed out, or link down) within its attempts' time, counted
    from when the commands ahead of it have ended; an ack always means the glove got it."""
    rng = random.Random(seed)
    shell = connected()
    cfg = shell.config
    per_command_s = cfg.reply_timeout_ms * (cfg.command_retries + 1) / 1000.0
    start = shell.now_s
    agenda: list[tuple[float, int, str, object]] = []  # (time, order, what, payload)
    order = 0

    def schedule(t_s: float, what: str, payload: object) -> None:
        nonlocal order
        order += 1
        heapq.heappush(agenda, (t_s, order, what, payload))

    for i, t in enumerate(sorted(submits_s)):
        schedule(start + t, "submit", Play(1, i, 0))
    glove_got: set[int] = set()
    bounds: dict[object, float] = {}
    seen = len(shell.sent)
    end_s = start + 3.0 + len(submits_s) * per_command_s + 0.5
    while shell.now_s < end_s:
        # Frames the session sent since the last step travel to the glove, and its answers back.
        for t_sent, frame in shell.sent[seen:]:
            if rng.random() >= loss_to_glove:
                schedule(t_sent + delay_s / 2, "glove", frame)
        seen = len(shell.sent)
        next_s = min(shell.session.next_deadline_s(shell.now_s), agenda[0][0] if agenda else end_s, end_s)
        shell.now_s = max(shell.now_s, next_s)
        while agenda and agenda[0][0] <= shell.now_s:
            _, _, what, payload = heapq.heappop(agenda)
            if what == "submit":
                bounds[payload] = shell.now_s + (shell.session.pending + 1) * per_command_s + 1e-6
                shell.submit(payload)
            elif what == "glove":
                if isinstance(payload.message, Play):
                    glove_got.add(payload.message.repeat)
                reply = glove_answer(payload)
                if reply is not None and rng.random() >= loss_to_host:
                    schedule(shell.now_s + delay_s / 2, "host", (reply, payload.seq))
            else:
                shell.receive(*payload)
        shell.tick()
        for command, bound in bounds.items():
            assert shell.results(command) or shell.now_s <= bound, f"{command} unfinished at {shell.now_s - start:.3f} s"
    for command in bounds:
        (result,) = shell.results(command)
        assert result.outcome in (Outcome.ACKED, Outcome.TIMED_OUT, Outcome.LINK_DOWN), result
        if result.ok:
            assert command.repeat in glove_got, "acked, but the glove never received it"
        assert result.attempts <= cfg.command_retries + 1
    assert shell.session.pending == 0
    assert shell.session.state in (LinkState.UP, LinkState.DOWN)


@settings(max_examples=60, deadline=None)
@given(data=st.binary(max_size=400), chunk=st.integers(1, 64))
def test_any_bytes_from_the_glove_never_break_the_session(data, chunk):
    shell = connected()
    shell.submit(Play(5, 1, 0))
    for i in range(0, len(data), chunk):
        shell.receive_bytes(data[i:i + chunk])
        shell.now_s += 0.01
        shell.tick()
    shell.run_for(2.0)
    assert shell.results(Play(5, 1, 0)), "the command ended anyway"
    assert shell.session.state in (LinkState.UP, LinkState.DOWN)
