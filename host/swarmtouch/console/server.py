"""The console's web server: aiohttp on its own thread and event loop, never touching the loop thread.

A fan-out thread waits for each snapshot the loop puts in the slot, formats it (only while a
browser is connected) and wakes each browser's sender on the event loop; nothing polls.

``GET /`` is the page (``static/``, shipped in the package), ``GET /ws`` a WebSocket that
streams the newest snapshot to each browser (each client has its own one-slot mailbox, so a
slow tab drops snapshots instead of delaying the others) and takes commands::

    {"cmd": "land", "token": "..."}                       -> the runtime's request_stop(origin)
    {"cmd": "estop", "guard": "confirmed", "token": "..."} -> the runtime's emergency_stop(origin)

Off loopback a token is required on the WebSocket (``?token=``) and on every command. A
WebSocket whose browser ``Origin`` is not this server is refused, so a web page elsewhere
cannot drive the swarm through the operator's browser.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import json
import math
import secrets
import threading
import time
from importlib import resources
from pathlib import Path
from typing import Any, Callable
from urllib.parse import urlsplit

from aiohttp import WSCloseCode, WSMsgType, web

from swarmtouch.console.publisher import LatestSlot
from swarmtouch.paramsets import ConfigError

#: Command names the page sends, and what the runtime calls them.
COMMANDS = ("land", "estop")

#: How often the fan-out thread looks for a new snapshot [s], once the next one is due. The loop does
#: not wake it (a futex wake from the loop thread cost the loop's call p50 33 us, p99 330 us in a
#: flight); a bare ``time.sleep`` poll costs a few microseconds of the server thread, mostly while
#: the loop sleeps between ticks, and adds at most this much to snapshot -> page latency.
FAN_OUT_POLL_S = 0.002

#: How long the fan-out thread sleeps after a snapshot before polling, in snapshot periods: the
#: publisher sends at most every 0.95 periods (on the loop's ticks), so polling starts a little
#: before the next is due.
FAN_OUT_IDLE_PERIODS = 0.9

#: How often it looks once no snapshot has come for two periods [s] (the run not started, or over,
#: or the bench's silent seconds): 100 wake-ups a second instead of 500, each of which wants the GIL;
#: the first snapshot after such a silence reaches the page up to this much later.
FAN_OUT_SLOW_POLL_S = 0.01

#: How long closing waits to hand each browser the run's last snapshot [s].
CLOSE_SEND_S = 1.0

#: How long :meth:`ConsoleServer.start` waits for the socket to be bound [s].
START_TIMEOUT_S = 10.0


class ConsoleError(ConfigError):
    """The console cannot start (port taken, bad host); the message says what to do (exit 1, one line)."""


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A fresh random token (128 bits, URL-safe)."""
    return secrets.token_urlsafe(16)


class _Client:
    def __init__(self, ws: web.WebSocketResponse) -> None:
        self.ws = ws
        self.wake = asyncio.Event()
        self.sent = 0
        self.has_layout = False  # sent the run's layout (once, before its first snapshot)
        self.last_text: str | None = None  # the snapshot last sent (the very string: no resend)


class ConsoleServer:
    """The console's server thread.

    Parameters
    ----------
    host : str
        Address to bind (``127.0.0.1`` by default; anything else needs ``token``).
    port : int
        TCP port; 0 picks a free one (see :attr:`port` after :meth:`start`).
    token : str, optional
        Required on the WebSocket and every command; must be given when ``host`` is not loopback.
    on_command : callable, optional
        ``on_command(name, origin) -> str`` runs a command (``"land"``, ``"estop"``) and says
        what happened; set it (or :attr:`on_command`) once the runtime exists.
    static_dir : path, optional
        The page's files (default: the package's ``static/``; the page bench serves another
        version of the page beside it).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, *, token: str | None = None,
                 on_command: Callable[[str, str], str] | None = None, static_dir: Any = None) -> None:
        if not is_loopback(host) and not token:
            raise ConsoleError(f"--console-host {host}: not loopback, so the console needs a token")
        self.host, self.port, self.token = host, port, token
        self.on_command = on_command
        self.static_dir = Path(static_dir) if static_dir is not None else resources.files("swarmtouch.console") / "static"
        self.slot = LatestSlot()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner: web.AppRunner | None = None
        self._clients: set[_Client] = set()
        self._latest_item: Any = None  # the newest snapshot taken from the slot ...
        self._latest_text: str | None = None  # ... and its JSON, once someone needed it
        self._layout_text: str | None = None  # the run's layout message, sent once to each browser
        self._render_lock = threading.Lock()
        self._closing = threading.Event()
        self._stop_lock = threading.Lock()
        self._fan_out_thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.commands_seen: list[dict[str, Any]] = []

    # ------------------------------------------------------------------ thread side

    @property
    def url(self) -> str:
        """The page's address (with the token, if there is one)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    def start(self) -> "ConsoleServer":
        """Bind and serve on a daemon thread; returns once the port is bound (raises ConsoleError if not)."""
        self._thread = threading.Thread(target=self._main, name="console-server", daemon=True)
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT_S):
            raise ConsoleError(f"console server did not start in {START_TIMEOUT_S} s")
        if self._error is not None:
            raise ConsoleError(f"console cannot listen on {self.host}:{self.port} ({self._error}); "
                               "give another port with --console PORT") from None
        return self

    def stop(self) -> None:
        """Send each browser the newest snapshot, close every WebSocket and the socket, end the threads
        (idempotent, from any thread)."""
        with self._stop_lock:
            first = not self._closing.is_set()
            self._closing.set()
        if self._fan_out_thread is not None:
            self._fan_out_thread.join(5.0)
        loop = self._loop
        if first and loop is not None and self._thread is not None and self._thread.is_alive():
            asyncio.run_coroutine_threadsafe(self._shutdown(), loop)
        if self._thread is not None:
            self._thread.join(5.0)

    def __enter__(self) -> "ConsoleServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _main(self) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._serve())
        except BaseException as exc:  # reported by start()
            self._error = exc
            self._ready.set()
            loop.close()
            return
        self._loop = loop
        self._fan_out_thread = threading.Thread(target=self._fan_out_main, name="console-fan-out", daemon=True)
        self._fan_out_thread.start()
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.close()

    async def _serve(self) -> None:
        app = web.Application()
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._websocket)
        app.router.add_static("/static/", str(self.static_dir))
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        await site.start()
        self.port = self._runner.addresses[0][1]

    async def _shutdown(self) -> None:
        text = self._newest_text()  # the run's last snapshot (its outcome)
        for client in list(self._clients):
            try:  # the last state, then a normal close: the page keeps showing how the run ended
                if text is not None:
                    await asyncio.wait_for(self._send(client, text), CLOSE_SEND_S)
                await client.ws.close(code=WSCloseCode.GOING_AWAY, message=b"run over")
            except (ConnectionError, RuntimeError, asyncio.TimeoutError):
                pass
        if self._runner is not None:
            await self._runner.cleanup()
        asyncio.get_running_loop().stop()

    def _fan_out_main(self) -> None:
        """Each snapshot the loop puts: format it (only if a browser is there) and wake the senders."""
        seen, noticed_s = -1, -math.inf
        while not self._closing.is_set():
            if self.slot.put_count == seen:  # an int read under the GIL: no lock, no wake-up needed
                late = time.monotonic() - noticed_s > 2 * self.slot.period_s
                time.sleep(FAN_OUT_SLOW_POLL_S if late else FAN_OUT_POLL_S)
                continue
            seen, noticed_s = self.slot.put_count, time.monotonic()
            if not self._clients:  # nobody watching: keep it unformatted for whoever comes
                self._newest_text(formatted=False)
            elif self._newest_text() is not None and self._loop is not None:
                self._loop.call_soon_threadsafe(self._wake_clients)  # from this thread, never the loop's
            # The next snapshot is at least 0.95 periods after this one (counted from when it was
            # seen, not from when formatting ended, which a busy machine can delay by tens of ms).
            self._closing.wait(max(0.0, noticed_s + FAN_OUT_IDLE_PERIODS * self.slot.period_s - time.monotonic()))

    def _newest_text(self, *, formatted: bool = True) -> str | None:
        """The newest snapshot as JSON, formatted at most once (any thread); ``formatted=False``
        only takes it from the slot."""
        with self._render_lock:
            item = self.slot.take()
            if item is not None:
                self._latest_item, self._latest_text = item, None
                if self._layout_text is None and getattr(item, "layout", None) is not None:
                    self._layout_text = json.dumps({"type": "layout", "layout": item.layout}, separators=(",", ":"))
            if formatted and self._latest_text is None and self._latest_item is not None:
                snap = self._latest_item
                if hasattr(snap, "render"):  # a captured tick: formatted here, off the loop thread
                    snap = snap.render()
                self._latest_text = json.dumps(snap, separators=(",", ":"))
            return self._latest_text

    def _wake_clients(self) -> None:
        for client in self._clients:
            client.wake.set()

    # ------------------------------------------------------------------ HTTP

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(self.static_dir / "index.html",
                                headers={"Cache-Control": "no-store"})

    def _token_ok(self, given: Any) -> bool:
        if not self.token:
            return True
        return isinstance(given, str) and hmac.compare_digest(given.encode(), self.token.encode())

    def _origin_ok(self, request: web.Request) -> bool:
        origin = request.headers.get("Origin")
        if origin is None:  # not a browser (a script on this machine): the token still applies
            return True
        return urlsplit(origin).netloc == request.host

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        if not self._origin_ok(request):
            return web.Response(status=403, text="console: WebSocket from another site refused\n")
        if not self._token_ok(request.query.get("token")):
            return web.Response(status=403, text="console: missing or wrong token (open the URL printed at start)\n")
        # No permessage-deflate: a snapshot is ~1 kB, and compressing it here and inflating it in the
        # browser is CPU on the flying machine for bandwidth nobody lacks (20 kB/s).
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=4096, compress=False)
        await ws.prepare(request)
        client = _Client(ws)
        self._clients.add(client)
        if self._newest_text() is not None:  # a new tab gets the newest snapshot at once
            client.wake.set()
        sender = asyncio.create_task(self._send_loop(client))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    await ws.send_str(json.dumps(self._command(msg.data, request.remote or "?")))
        finally:
            self._clients.discard(client)
            sender.cancel()
        return ws

    async def _send_loop(self, client: _Client) -> None:
        while not client.ws.closed:
            await client.wake.wait()
            client.wake.clear()
            if self._latest_text is not None:
                try:
                    await self._send(client, self._latest_text)
                except (ConnectionError, RuntimeError):
                    return

    async def _send(self, client: _Client, text: str) -> None:
        """One snapshot's JSON (the same text for every browser), after the layout if this browser lacks it.

        A snapshot already sent is not sent again: a tab that connects just as a snapshot is
        formatted is woken twice for it (by its own connect and by the fan-out).
        """
        if text is client.last_text:
            return
        client.last_text = text
        if not client.has_layout and self._layout_text is not None:
            client.has_layout = True
            await client.ws.send_str(self._layout_text)
        await client.ws.send_str(text)
        client.sent += 1

    def _command(self, text: str, remote: str) -> dict[str, Any]:
        """Check and run one command; the reply says what happened (``ok`` false with the reason if refused).

        The reply carries ``received_unix_s``, when the server took the command (the bench times
        the stages of Land all with it: click, server, loop, land sent, drones down).
        """
        received_unix_s = time.time()
        try:
            message = json.loads(text)
            name = message["cmd"]
        except (ValueError, TypeError, KeyError):
            return {"type": "reply", "ok": False, "text": "not a command: send {\"cmd\": \"land\"} or {\"cmd\": \"estop\", ...}"}
        reply = {"type": "reply", "cmd": name, "id": message.get("id"), "received_unix_s": received_unix_s}
        if not self._token_ok(message.get("token")):
            return {**reply, "ok": False, "text": "wrong or missing token: command refused"}
        if name not in COMMANDS:
            return {**reply, "ok": False, "text": f"unknown command {name!r}: use one of {', '.join(COMMANDS)}"}
        if name == "estop" and message.get("guard") not in ("confirmed", "held"):
            return {**reply, "ok": False, "text": "emergency stop needs its guard: confirm, or hold the button for 1 s"}
        self.commands_seen.append({"cmd": name, "remote": remote, "guard": message.get("guard")})
        if self.on_command is None:
            return {**reply, "ok": False, "text": "no run yet: nothing to stop"}
        return {**reply, "ok": True, "text": self.on_command(name, "console")}
