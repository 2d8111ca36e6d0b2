"""GloveSession, the link's pure core, stepped in simulated time: every path in milliseconds.

Defaults of the link config: reply_timeout_ms 300, command_retries 2, heartbeat 250 ms, probe
500 ms, link_timeout 1500 ms, reconnect 500 ms.
"""

from __future__ import annotations

import pytest

from tests.glove_link.session_sim import GLOVE_IDENTITY, SimulatedShell, config, connected
from swarmtouch import protocol
from swarmtouch.links.glove.commands import Outcome
from swarmtouch.links.glove.patterns import CustomPattern
from swarmtouch.links.glove.session_types import (CloseTransport, ConnectFailed, Connected, GloveEvent,
                                                  GloveProtocolMismatch, GloveRestarted, LinkLost, LinkRestored,
                                                  LinkState, SupplyLow, Upload)
from swarmtouch.links.glove.transports import DeliveryReport
from swarmtouch.protocol import (Ack, Boot, DefinePattern, Event, EventKind, GetStatus, Heartbeat, Identify, Identity,
                                 Nack, NackReason, Ping, Play, Pong, Status, Step, Stop)

PLAY = Play(5, 1, 0)
STEPS = (Step((0, 0, 2, 0, 0), 300, 600),)


# ------------------------------------------------------------------ connecting

def test_connect_asks_who_the_glove_is_and_comes_up_on_our_identity():
    shell = SimulatedShell(config())
    shell.start()
    assert shell.sent_messages() == [Identify()]
    assert shell.session.state is LinkState.CONNECTING
    shell.receive(GLOVE_IDENTITY, shell.last_sent().seq, delay_s=0.004)
    assert shell.session.state is LinkState.UP
    assert shell.events == [Connected(GLOVE_IDENTITY)]
    assert shell.session.identity == GLOVE_IDENTITY


def test_connect_keeps_asking_until_its_deadline_then_fails_with_the_transports_hint():
    shell = SimulatedShell(config())
    shell.start(timeout_s=1.0)
    shell.run_for(1.0)
    assert shell.sent_messages() == [Identify()] * 4  # at 0, 0.3, 0.6 and 0.9 s
    (failed,) = shell.events_of(ConnectFailed)
    assert "no answer from the glove through sim port" in str(failed.error)
    assert "is the simulated glove there?" in str(failed.error)
    assert shell.session.state is LinkState.CLOSED and not shell.transport_open


@pytest.mark.parametrize("identity, what", [
    (Identity(0x12345678, protocol.PROTOCOL_VERSION, 1, 0, 0), "speaks protocol 0x12345678"),
    (Identity(protocol.SCHEMA_HASH, protocol.PROTOCOL_VERSION + 1, 1, 0, 0), f"(v{protocol.PROTOCOL_VERSION + 1})"),
], ids=["schema hash", "protocol version"])
def test_a_glove_with_another_protocol_is_refused_at_connect_with_make_flash(identity, what):
    shell = SimulatedShell(config())
    shell.start()
    shell.receive(identity, shell.last_sent().seq)
    (failed,) = shell.events_of(ConnectFailed)
    assert isinstance(failed.error, GloveProtocolMismatch) and failed.error.identity == identity
    assert what in str(failed.error) and "make flash" in str(failed.error)
    assert shell.session.state is LinkState.CLOSED


def test_another_firmware_version_of_the_same_protocol_connects():
    shell = SimulatedShell(config())
    shell.start()
    other = Identity(protocol.SCHEMA_HASH, protocol.PROTOCOL_VERSION, 9, 9, 9)
    shell.receive(other, shell.last_sent().seq)
    assert shell.events == [Connected(other)]


def test_custom_patterns_are_defined_after_connect_before_any_command():
    patterns = (CustomPattern(0, "a", STEPS), CustomPattern(2, "b", STEPS))
    shell = SimulatedShell(config(custom_patterns=patterns))
    shell.start()
    shell.receive(GLOVE_IDENTITY, shell.last_sent().seq)
    shell.submit(PLAY)  # queued behind the uploads
    shell.tick()
    assert shell.sent_messages()[1:] == [DefinePattern(0, STEPS)]
    for _ in range(3):
        shell.answer_all(since=len(shell.sent) - 1)
        shell.tick()
    assert [type(m).__name__ for m in shell.sent_messages()] == ["Identify", "DefinePattern", "DefinePattern", "Play"]
    assert [f.ticket for f in shell.finished[1:3]] == [Upload(p, "connect") for p in patterns]
    assert shell.outcome(PLAY) is Outcome.ACKED
    assert shell.session.stats.snapshot({}).custom_uploads == 2


# ------------------------------------------------------------------ commands

def test_a_command_goes_out_at_once_and_its_ack_finishes_it():
    shell = connected()
    shell.submit(PLAY)
    frame = shell.last_sent()
    assert frame.message == PLAY
    shell.receive(Ack(frame.seq, Play.MSG_ID), delay_s=0.020)
    (result,) = shell.results(PLAY)
    assert result.ok and result.attempts == 1 and result.reply == Ack(frame.seq, Play.MSG_ID)
    assert shell.session.stats.snapshot({}).acks == 1


def test_a_nack_finishes_the_command_with_its_reason():
    shell = connected()
    shell.submit(PLAY)
    shell.receive(Nack(shell.last_sent().seq, Play.MSG_ID, NackReason.LOWER_PRIORITY))
    (result,) = shell.results(PLAY)
    assert result.outcome is Outcome.NACKED and result.nack_reason is NackReason.LOWER_PRIORITY
    assert "LOWER_PRIORITY" in result.detail
    assert shell.session.stats.snapshot({}).nacks == {"LOWER_PRIORITY": 1}


def test_a_nack_with_a_reason_this_host_does_not_know_still_finishes_it():
    shell = connected()
    shell.submit(PLAY)
    shell.receive(Nack(shell.last_sent().seq, Play.MSG_ID, 200))
    (result,) = shell.results(PLAY)
    assert result.outcome is Outcome.NACKED and result.nack_reason is None and "200" in result.detail


def test_a_missing_reply_is_retried_with_the_same_seq_then_times_out():
    shell = connected()
    start = shell.now_s
    shell.submit(PLAY)
    shell.run_for(0.95)
    plays = [(t - start, f.seq) for t, f in shell.sent if isinstance(f.message, Play)]
    assert [round(t, 3) for t, _ in plays] == [0.0, 0.3, 0.6]
    assert len({seq for _, seq in plays}) == 1
    (result,) = shell.results(PLAY)
    assert result.outcome is Outcome.TIMED_OUT and result.attempts == 3
    assert "no reply after 3 attempts of 300 ms" in result.detail
    counters = shell.session.stats.snapshot({})
    assert (counters.retries, counters.reply_timeouts) == (2, 1)


def test_a_command_is_never_retried_after_the_gloves_retry_window():
    """A worker held up past the window (a starved machine) gives up rather than play it twice."""
    shell = connected(reply_timeout_ms=600, command_retries=2)  # retries at 0.6 and 1.2 s: inside 2 s
    shell.submit(PLAY)
    shell.receive(Pong(0), delay_s=1.4)  # the glove is alive, but the worker wakes late:
    shell.tick()  # a retry now could reach the glove after the window
    assert len(shell.sent_messages(Play)) == 1
    assert shell.outcome(PLAY) is Outcome.TIMED_OUT
    shell.submit(GetStatus(), "query")  # a query may be answered twice: retried however late
    shell.receive(Pong(0), delay_s=1.4)
    shell.tick()
    assert len(shell.sent_messages(GetStatus)) == 2
    assert shell.session.state is LinkState.UP


def test_a_late_reply_to_an_earlier_attempt_still_finishes_the_command():
    shell = connected()
    shell.submit(PLAY)
    seq = shell.last_sent().seq
    shell.run_for(0.35)  # retried once
    shell.receive(Ack(seq, Play.MSG_ID))  # the first attempt's ack, late
    (result,) = shell.results(PLAY)
    assert result.ok and result.attempts == 2


def test_a_reply_after_the_command_timed_out_is_dropped_as_unmatched():
    shell = connected()
    shell.submit(PLAY)
    seq = shell.last_sent().seq
    shell.run_for(1.0)
    shell.submit(Stop())
    shell.receive(Ack(seq, Play.MSG_ID))  # far too late: it must not finish the Stop
    assert shell.results(Stop()) == []
    assert shell.session.stats.snapshot({}).drops["unmatched_reply"] == 1
    shell.receive(Ack(shell.last_sent().seq, Stop.MSG_ID))
    assert shell.outcome(Stop()) is Outcome.ACKED


def test_commands_go_one_at_a_time_and_a_full_queue_refuses_at_once():
    shell = connected(max_queued_commands=2)
    tickets = [f"cmd{i}" for i in range(4)]
    for ticket in tickets:
        shell.submit(Stop(), ticket)
    assert len(shell.sent_messages(Stop)) == 1  # stop-and-wait
    assert shell.outcome("cmd3") is Outcome.QUEUE_FULL
    for _ in range(3):
        shell.receive(Ack(shell.last_sent().seq, Stop.MSG_ID))
        shell.tick()
    assert [shell.outcome(t) for t in tickets[:3]] == [Outcome.ACKED] * 3


def test_queries_finish_with_their_reply():
    shell = connected()
    shell.submit(GetStatus(), "status")
    status = Status(1, 0, 0, protocol.SCHEMA_HASH, supply_mv=4900)
    shell.receive(status, 77)  # a reply of the right type answers a query whatever its seq
    (result,) = shell.results("status")
    assert result.ok and result.reply == status
    nonce = shell.session.next_nonce()
    shell.submit(Ping(nonce), "ping")
    shell.receive(Pong(nonce + 1))  # another ping's pong
    assert shell.results("ping") == []
    shell.receive(Pong(nonce))
    assert shell.outcome("ping") is Outcome.ACKED


# ------------------------------------------------------------------ keeping the link alive

def test_a_quiet_link_gets_heartbeats_and_probes_and_stays_up_while_the_glove_answers():
    shell = connected()
    start = shell.now_s
    answered = len(shell.sent)
    for _ in range(40):  # 2 s in steps of 50 ms; the glove answers each probe at once
        shell.run_for(0.05)
        for _, frame in shell.sent[answered:]:
            if isinstance(frame.message, Ping):
                shell.receive(Pong(frame.message.nonce), frame.seq)
        answered = len(shell.sent)
    times = [round(t - start, 3) for t, f in shell.sent if isinstance(f.message, (Heartbeat, Ping))]
    assert all(b - a <= 0.25 + 1e-9 for a, b in zip([0.0] + times, times))  # never 250 ms silent
    assert shell.sent_messages(Ping), "a silent glove is probed"
    assert shell.session.state is LinkState.UP


def test_events_from_the_glove_reach_the_callbacks_and_are_counted():
    shell = connected()
    event = Event(EventKind.WATCHDOG, 5, 1234)
    shell.receive(event)
    assert shell.events_of(GloveEvent) == [GloveEvent(event)]
    assert shell.session.stats.snapshot({}).events == {"WATCHDOG": 1}


# ------------------------------------------------------------------ losing and restoring the link

def test_silence_loses_the_link_fails_waiting_commands_and_refuses_new_ones():
    shell = connected()
    lost_at = shell.now_s + 1.5
    shell.submit(PLAY)
    shell.submit(Stop())
    shell.run_until(lost_at - 0.01)
    assert shell.session.state is LinkState.UP
    assert shell.outcome(PLAY) is Outcome.TIMED_OUT
    shell.run_until(lost_at + 0.01)
    (lost,) = shell.events_of(LinkLost)
    assert "nothing from the glove for 15" in lost.reason and "sim port" in lost.reason
    assert shell.outcome(Stop()) in (Outcome.LINK_DOWN, Outcome.TIMED_OUT)
    shell.submit(PLAY, "after")
    assert shell.outcome("after") is Outcome.LINK_DOWN
    assert shell.session.stats.snapshot({}).link_losses == 1


def test_a_lost_link_asks_again_every_reconnect_period_and_is_restored_by_our_identity():
    shell = connected(custom_patterns=(CustomPattern(1, "mine", STEPS),))
    shell.run_for(1.6)
    assert shell.session.state is LinkState.DOWN
    before = len(shell.sent_messages(Identify))
    shell.run_for(1.0)
    assert len(shell.sent_messages(Identify)) - before == 2  # every 500 ms
    shell.receive(GLOVE_IDENTITY, shell.last_sent().seq)
    assert shell.events_of(LinkRestored) == [LinkRestored(GLOVE_IDENTITY)]
    shell.tick()
    assert shell.last_sent().message == DefinePattern(1, STEPS)  # it may have restarted while away
    shell.answer_all(since=len(shell.sent) - 1)
    assert shell.finished[-1].ticket == Upload(CustomPattern(1, "mine", STEPS), "reconnect")
    assert shell.session.stats.snapshot({}).reconnects == 1


def test_a_glove_that_comes_back_with_another_protocol_stays_down_with_the_reason():
    shell = connected()
    shell.run_for(2.1)
    foreign = Identity(0xDEADBEEF, protocol.PROTOCOL_VERSION, 2, 0, 0)
    shell.receive(foreign)
    assert shell.session.state is LinkState.DOWN
    assert "make flash" in shell.session.down_reason
    shell.receive(GLOVE_IDENTITY)  # reflashed again
    assert shell.session.state is LinkState.UP


def test_a_reflashed_glove_answering_our_frames_as_foreign_loses_the_link():
    shell = connected()
    shell.receive(Identity(0xDEADBEEF, protocol.PROTOCOL_VERSION, 2, 0, 0))
    (lost,) = shell.events_of(LinkLost)
    assert "0xDEADBEEF" in lost.reason and "make flash" in lost.reason


def test_a_transport_failure_closes_it_loses_the_link_and_reopens_it_later():
    shell = connected()
    shell.submit(PLAY)
    out = shell.apply(shell.session.transport_failed("/dev/ttyACM0 stopped working", shell.now_s))
    assert isinstance(out.actions[0], CloseTransport) and not shell.transport_open
    assert shell.outcome(PLAY) is Outcome.LINK_DOWN
    assert shell.events_of(LinkLost)[0].reason == "/dev/ttyACM0 stopped working"
    shell.reopen_works = False
    shell.run_for(0.6)
    assert shell.reopens == 1 and shell.session.state is LinkState.DOWN
    shell.reopen_works = True
    sent = len(shell.sent)
    shell.run_for(0.5)
    assert shell.reopens == 2 and shell.sent_messages()[sent:] == [Identify()]
    shell.answer_all(since=sent)
    assert shell.session.state is LinkState.UP


def test_a_transport_failure_while_connecting_fails_the_connect():
    shell = SimulatedShell(config())
    shell.start()
    shell.apply(shell.session.transport_failed("unplugged", shell.now_s))
    (failed,) = shell.events_of(ConnectFailed)
    assert "failed while connecting: unplugged" in str(failed.error)


def test_consecutive_delivery_failures_lose_the_link_without_waiting_for_silence():
    shell = connected(delivery_failures_for_loss=3)
    shell.submit(PLAY)
    token = shell.session._current.token
    shell.apply(shell.session.delivery(DeliveryReport(token, False, "no ACK (0x01)"), shell.now_s))
    assert shell.outcome(PLAY) is Outcome.DELIVERY_FAILED
    shell.apply(shell.session.delivery(DeliveryReport(99, False, superseded=True), shell.now_s))
    for _ in range(2):
        shell.apply(shell.session.delivery(DeliveryReport(100, False, "no ACK (0x01)"), shell.now_s))
    (lost,) = shell.events_of(LinkLost)
    assert "3 transmissions in a row were not delivered" in lost.reason
    counters = shell.session.stats.snapshot({})
    assert (counters.delivery_failures, counters.deliveries_unconfirmed) == (3, 1)


# ------------------------------------------------------------------ restarts, noise

def test_a_boot_announces_a_restart_and_the_custom_patterns_go_again_first():
    pattern = CustomPattern(0, "mine", STEPS)
    shell = connected(custom_patterns=(pattern,))
    shell.submit(Stop())
    shell.receive(Boot())
    shell.receive(Ack(shell.last_sent().seq, Stop.MSG_ID))
    shell.tick()
    assert shell.events_of(GloveRestarted) == [GloveRestarted(GLOVE_IDENTITY)]
    assert shell.last_sent().message == DefinePattern(0, STEPS)
    assert shell.session.stats.snapshot({}).glove_restarts == 1


def test_an_unprompted_identity_is_not_a_restart():
    shell = connected()
    shell.receive(GLOVE_IDENTITY)
    assert shell.events_of(GloveRestarted) == [] and shell.session.state is LinkState.UP
    assert shell.session.stats.snapshot({}).identity_replies == 1


def test_noise_is_counted_and_changes_nothing():
    shell = connected()
    shell.submit(PLAY)
    good = protocol.encode_frame(Ack(shell.last_sent().seq, Play.MSG_ID), shell.last_sent().seq)
    corrupt = bytearray(good)
    corrupt[4] ^= 0x40
    shell.receive_bytes(b"\x00\x13\x37\xff\xfe\x00" + bytes(corrupt) + b"\x00\x00\x00")
    assert shell.results(PLAY) == [] and shell.session.state is LinkState.UP
    drops = shell.session.stats.snapshot({}).drops
    assert sum(drops.values()) >= 2
    shell.receive_bytes(good)
    assert shell.outcome(PLAY) is Outcome.ACKED


def test_a_supply_below_the_threshold_warns_once_per_dip():
    shell = connected(supply_warning_mv=4500, supply_check_period_ms=1000)
    statuses = []
    for supply_mv in (5000, 4400, 4300, 4700, 4400):
        shell.run_for(1.0)
        query = shell.last_sent()
        assert isinstance(query.message, (GetStatus, Heartbeat, Ping))
        status = Status(1, 0, 0, protocol.SCHEMA_HASH, supply_mv=supply_mv)
        shell.receive(status, 0)
        statuses.append(status)
    assert shell.sent_messages(GetStatus)
    assert shell.events_of(SupplyLow) == [SupplyLow(4400), SupplyLow(4400)]
    assert shell.session.supply.last_mv == 4400


def test_close_finishes_everything_as_closed():
    shell = connected()
    shell.submit(PLAY)
    shell.submit(Stop())
    shell.apply(shell.session.close())
    assert [shell.outcome(PLAY), shell.outcome(Stop())] == [Outcome.CLOSED, Outcome.CLOSED]
    assert shell.session.state is LinkState.CLOSED and not shell.transport_open
    shell.submit(PLAY, "later")
    assert shell.outcome("later") is Outcome.CLOSED
