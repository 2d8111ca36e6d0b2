"""The console for one command (``run``, ``demo``): start the server, wire the runtime to it, stop it."""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING, Any, Callable, Iterator

from swarmtouch.console.publisher import ConsolePublisher

if TYPE_CHECKING:
    from swarmtouch.console.server import ConsoleServer

#: ``--console`` without a port.
DEFAULT_PORT = 8080


def run_command(runtime: Any, name: str, origin: str) -> str:
    """Run a console command through the runtime's own stop path (the terminal's Ctrl-C path)."""
    if name == "land":
        runtime.request_stop(origin=origin)
        return "landing every drone"
    if name == "estop":
        return "emergency stop: motors cut" if runtime.emergency_stop(origin=origin) else "no swarm connected yet"
    raise ValueError(f"unknown console command {name!r}")


def publishers(server: ConsoleServer | None) -> tuple:
    """The runtime's publishers for ``server`` (none without a console)."""
    return () if server is None else (ConsolePublisher(server.slot),)


def attach(server: ConsoleServer | None, runtime: Any) -> None:
    """Send the server's commands to ``runtime`` from now on."""
    if server is not None:
        server.on_command = lambda name, origin: run_command(runtime, name, origin)


@contextlib.contextmanager
def open_console(port: int | None, host: str = "127.0.0.1",
                 say: Callable[[str], None] | None = print) -> Iterator[ConsoleServer | None]:
    """Serve the console while the block runs (``port`` None: no console, yields None).

    Off loopback a fresh token is made and printed with the URL.
    """
    if port is None:
        yield None
        return
    # aiohttp only when a console is asked for: every `run` and `demo` imports this module.
    from swarmtouch.console.server import ConsoleServer, is_loopback, new_token

    token = None if is_loopback(host) else new_token()
    server = ConsoleServer(host, port, token=token).start()
    if say is not None:
        say(f"console: {server.url}" + ("" if token is None else f"  (token {token}: needed off this machine)"))
    try:
        yield server
    finally:
        server.stop()
