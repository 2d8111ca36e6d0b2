"""Fixtures: the native glove emulator behind a pty, the XBee module emulator, a line proxy, links.

Everything the host talks to is real: pyserial and digi-xbee on ptys, into the firmware's own
core compiled natively. Timelines are checked on the emulator's stepped clock, which is exact;
the few tests that need real time (watchdog, lost link) use generous margins.
"""

from __future__ import annotations

from typing import Iterator

import pytest

from swarmtouch.links.glove.link import GloveLink
from swarmtouch.links.glove.config import parse_glove_config
from swarmtouch_sim.glove import GloveEmulator, emulator_binary
from swarmtouch_sim.glove.line_proxy import SerialLineProxy
from swarmtouch_sim.glove.xbee_emulator import XBeeModuleEmulator


@pytest.fixture(scope="session")
def emulator_path():
    return emulator_binary()


@pytest.fixture
def stepped_glove(emulator_path) -> Iterator[GloveEmulator]:
    with GloveEmulator(clock="stepped", binary=emulator_path) as glove:
        yield glove


class RestartingGlove:
    """Glove emulators started one after the other behind the same host port: the firmware
    restarting (a reset or brown-out) while the host's port, or its XBee, stays up."""

    def __init__(self, binary) -> None:
        self._binary = binary
        self._gloves: list[GloveEmulator] = []
        self.current = self._start()

    def _start(self) -> GloveEmulator:
        self._gloves.append(GloveEmulator(clock="stepped", binary=self._binary).start())
        return self._gloves[-1]

    def restart(self, bridge) -> GloveEmulator:
        """A new firmware process in place of the current one, behind ``bridge``; returns it."""
        old, self.current = self.current, self._start()
        bridge.attach_glove(self.current.port)
        old.close()
        return self.current

    def close(self) -> None:
        for glove in self._gloves:
            glove.close()


@pytest.fixture
def restarting_glove(emulator_path) -> Iterator[RestartingGlove]:
    gloves = RestartingGlove(emulator_path)
    try:
        yield gloves
    finally:
        gloves.close()


@pytest.fixture
def real_glove(emulator_path) -> Iterator[GloveEmulator]:
    with GloveEmulator(clock="real", binary=emulator_path) as glove:
        yield glove


@pytest.fixture
def bridges() -> Iterator[list]:
    """XBee emulators and line proxies started by a test, closed after it."""
    started: list = []
    yield started
    for bridge in started:
        bridge.close()


@pytest.fixture
def make_xbee(bridges):
    """``make_xbee(glove, api_mode=2, **kwargs)``: an XBee pair in front of ``glove``."""

    def make(glove: GloveEmulator, api_mode: int = 2, **kwargs) -> XBeeModuleEmulator:
        bridges.append(XBeeModuleEmulator(glove.port, api_mode=api_mode, **kwargs).start())
        return bridges[-1]

    return make


@pytest.fixture
def make_proxy(bridges):
    """``make_proxy(glove, **kwargs)``: a serial line proxy in front of ``glove``."""

    def make(glove: GloveEmulator, **kwargs) -> SerialLineProxy:
        bridges.append(SerialLineProxy(glove.port, **kwargs).start())
        return bridges[-1]

    return make


@pytest.fixture
def make_link():
    """``make_link(settings, connect=True, **callbacks)``: a GloveLink, closed after the test."""
    links: list[GloveLink] = []

    def make(settings: dict, connect: bool = True, **callbacks) -> GloveLink:
        link = GloveLink(parse_glove_config(settings), **callbacks)
        links.append(link)
        if connect:
            link.connect()
        return link

    yield make
    for link in links:
        link.close()
