"""The console's pure parts and its server, without a flight: glove levels, the publisher's rate
and drop-old slot, the server's token, guard and origin checks over a real socket."""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time

import aiohttp
import pytest

from swarmtouch.console.glove_levels import levels_at, pattern_steps
from swarmtouch.console.publisher import DEFAULT_RATE_HZ, MAX_RATE_HZ, ConsolePublisher, LatestSlot
from swarmtouch.console.server import ConsoleError, ConsoleServer
from swarmtouch.protocol import BUILTIN_PATTERNS, PatternId


def test_glove_levels_follow_the_firmware_timeline():
    cd = pattern_steps(PatternId.CD)
    assert cd == BUILTIN_PATTERNS["CD"].steps
    # CD: (1,0,0,0,1) 200 ms, gap 600, (0,2,0,2,0) 300 ms, gap 600, (0,0,3,0,0) 300 ms, gap 600.
    assert levels_at(cd, -1) == (0, 0, 0, 0, 0)
    assert levels_at(cd, 0) == (1, 0, 0, 0, 1)
    assert levels_at(cd, 199.9) == (1, 0, 0, 0, 1)
    assert levels_at(cd, 200) == (0, 0, 0, 0, 0)
    assert levels_at(cd, 800) == (0, 2, 0, 2, 0)
    assert levels_at(cd, 1700) == (0, 0, 3, 0, 0)
    assert levels_at(cd, 2000) == (0, 0, 0, 0, 0)
    assert levels_at(cd, 2600) == (0, 0, 0, 0, 0)  # one play, then off
    assert levels_at(cd, 2600, repeat=2) == (1, 0, 0, 0, 1)
    assert pattern_steps(PatternId.NONE) == ()
    assert levels_at((), 10) == (0, 0, 0, 0, 0)


def test_slot_keeps_only_the_newest():
    woken = []
    slot = LatestSlot(on_put=lambda: woken.append(1))
    slot.put(1)
    slot.put(2)
    assert slot.take() == 2 and slot.take() is None
    assert slot.dropped == 1 and len(woken) == 2


class _FakeSnapshots(ConsolePublisher):
    """Counts builds instead of reading a runtime (the rate limit is what is tested)."""

    def __init__(self, slot, **kwargs):
        super().__init__(slot, **kwargs)
        self.layout = {}

    def publish(self, runtime, now_s, *, force=False):
        import swarmtouch.console.snapshot as snapshot

        real = snapshot.capture
        snapshot.capture = lambda rt, t, final=False: type("C", (), {"t_s": t, "render": lambda self: {"t_s": t}})()
        try:
            super().publish(runtime, now_s, force=force)
        finally:
            snapshot.capture = real


def _sent_in_10_s_of_80_hz_ticks(**kwargs) -> list[float]:
    slot = LatestSlot()
    sent = []
    slot.on_put = lambda: sent.append(slot.take().render()["t_s"])
    pub = _FakeSnapshots(slot, **kwargs)
    for k in range(800):  # 10 s of 80 Hz ticks
        pub.publish(None, k / 80.0)
    return sent


def test_publisher_sends_at_most_20_per_second_from_80_hz_ticks():
    sent = _sent_in_10_s_of_80_hz_ticks(rate_hz=MAX_RATE_HZ)
    assert 195 <= len(sent) <= 201
    gaps = [b - a for a, b in zip(sent, sent[1:])]
    assert min(gaps) >= 0.95 * 0.05
    with pytest.raises(ValueError, match="rate"):
        ConsolePublisher(LatestSlot(), rate_hz=2 * MAX_RATE_HZ)


def test_the_console_sends_every_8th_tick_by_default_and_tells_the_server_its_period():
    sent = _sent_in_10_s_of_80_hz_ticks()
    assert DEFAULT_RATE_HZ == 10.0 and 99 <= len(sent) <= 101  # 10 Hz from 80 Hz ticks, not 8.9
    assert {round(b - a, 4) for a, b in zip(sent, sent[1:])} == {0.1}
    slot = LatestSlot()
    ConsolePublisher(slot, rate_hz=5.0)
    assert slot.period_s == 0.2  # the server's fan-out thread idles for most of it


def test_a_failing_snapshot_does_not_raise_into_the_loop():
    slot = LatestSlot()
    pub = ConsolePublisher(slot)
    pub.publish(object(), 0.0)  # not a runtime: the snapshot fails, publish does not
    assert pub.errors == 1 and slot.take()["type"] == "error"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _session(url, coro):
    async with aiohttp.ClientSession() as session:
        return await coro(session, url)


def test_server_streams_the_newest_snapshot_and_runs_guarded_commands():
    ran = []
    with ConsoleServer("127.0.0.1", 0, on_command=lambda name, origin: ran.append((name, origin)) or "done") as server:
        base = f"http://127.0.0.1:{server.port}"

        async def go(session, url):
            page = await (await session.get(url + "/")).text()
            js = await session.get(url + "/static/console.js")
            async with session.ws_connect(url + "/ws") as ws:
                server.slot.put({"type": "snapshot", "n": 1})
                first = json.loads((await ws.receive(timeout=5)).data)
                replies = []
                for msg in ({"cmd": "estop"}, {"cmd": "land"}, {"cmd": "estop", "guard": "held"}, "nonsense"):
                    await ws.send_str(msg if isinstance(msg, str) else json.dumps(msg))
                    replies.append(json.loads((await ws.receive(timeout=5)).data))
            async with session.ws_connect(url + "/ws") as late:  # a second tab gets the newest at once
                newest = json.loads((await late.receive(timeout=5)).data)
            try:
                async with session.ws_connect(url + "/ws", headers={"Origin": "http://evil.example"}):
                    foreign = 101
            except aiohttp.WSServerHandshakeError as exc:
                foreign = exc.status
            return page, js.status, first, replies, newest, foreign

        page, js_status, first, replies, newest, foreign = asyncio.run(_session(base, go))
    unguarded, land, estop, bad = replies
    assert "Emergency stop" in page and js_status == 200
    assert first["n"] == 1 and newest["n"] == 1
    assert not unguarded["ok"] and "guard" in unguarded["text"]
    assert land["ok"] and estop["ok"] and not bad["ok"]
    assert ran == [("land", "console"), ("estop", "console")]
    assert foreign == 403  # a page on another site cannot drive the swarm through the browser


def test_token_is_required_off_loopback_on_the_socket_and_every_command():
    with pytest.raises(ConsoleError, match="token"):
        ConsoleServer("0.0.0.0", 0)
    ran = []
    with ConsoleServer("0.0.0.0", 0, token="s3cret", on_command=lambda n, o: ran.append(n) or "ok") as server:
        base = f"http://127.0.0.1:{server.port}"

        async def go(session, url):
            statuses = []
            for query in ("", "?token=wrong"):
                try:
                    async with session.ws_connect(url + "/ws" + query):
                        statuses.append(101)
                except aiohttp.WSServerHandshakeError as exc:
                    statuses.append(exc.status)
            async with session.ws_connect(url + "/ws?token=s3cret") as ws:
                await ws.send_str(json.dumps({"cmd": "land"}))
                no_token = json.loads((await ws.receive(timeout=5)).data)
                await ws.send_str(json.dumps({"cmd": "land", "token": "s3cret"}))
                with_token = json.loads((await ws.receive(timeout=5)).data)
            return statuses, no_token, with_token

        statuses, no_token, with_token = asyncio.run(_session(base, go))
    assert statuses == [403, 403]
    assert not no_token["ok"] and "token" in no_token["text"]
    assert with_token["ok"] and ran == ["land"]
    assert "?token=s3cret" in server.url


def test_a_taken_port_is_one_clear_error():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        with pytest.raises(ConsoleError, match="--console PORT"):
            ConsoleServer("127.0.0.1", s.getsockname()[1]).start()


class _Counted:
    """A captured tick that counts how often it is formatted."""

    def __init__(self, n):
        self.n, self.renders = n, 0

    def render(self):
        self.renders += 1
        return {"type": "snapshot", "n": self.n}


def test_snapshots_are_formatted_only_for_a_browser_and_the_last_one_is_sent_on_close():
    server = ConsoleServer("127.0.0.1", 0).start()
    try:
        unseen = _Counted(1)
        server.slot.put(unseen)
        deadline = time.monotonic() + 10.0
        while server._latest_item is not unseen and time.monotonic() < deadline:
            time.sleep(0.01)
        assert server._latest_item is unseen  # the fan-out thread took it ...
        time.sleep(0.1)
        assert unseen.renders == 0  # ... and left it unformatted: nobody is watching
        last = _Counted(3)

        async def go(session, url):
            async with session.ws_connect(url + "/ws") as ws:
                first = json.loads((await ws.receive(timeout=5)).data)  # the newest, formatted for this tab
                second = _Counted(2)
                server.slot.put(second)
                got = json.loads((await ws.receive(timeout=5)).data)
                server.slot.put(last)  # the run's last state: the close sends it, then says why
                threading.Thread(target=server.stop).start()
                messages = []
                while (msg := await ws.receive(timeout=10)).type == aiohttp.WSMsgType.TEXT:
                    messages.append(json.loads(msg.data)["n"])
                return first, got, second.renders, messages, msg.extra

        first, got, second_renders, messages, reason = asyncio.run(_session(f"http://127.0.0.1:{server.port}", go))
    finally:
        server.stop()
    assert first["n"] == 1 and unseen.renders == 1
    assert got["n"] == 2 and second_renders == 1
    assert messages and messages[-1] == 3 and last.renders == 1
    assert reason == "run over"
