"""Fixtures for the motion-capture tests: a fake Motive server and a natnet source talking to it."""

from __future__ import annotations

from typing import Callable, Iterator

import pytest
from tests.mocap.mocap_testkit import RATE_HZ

from swarmtouch.mocap import MocapSource, create_source, parse_source_config
from swarmtouch.mocap.trajectory import SweepTrajectory
from swarmtouch_sim.mocap import FakeMotiveConfig, FakeMotiveServer, MocapScene


@pytest.fixture
def sweep() -> SweepTrajectory:
    return SweepTrajectory(peak_speed_mps=1.5, hold_start_s=0.05, hold_end_s=0.05)


@pytest.fixture
def make_server() -> Iterator[Callable[..., FakeMotiveServer]]:
    servers: list[FakeMotiveServer] = []

    def make(scene: MocapScene, **config) -> FakeMotiveServer:
        config.setdefault("rate_hz", RATE_HZ)
        server = FakeMotiveServer(scene, FakeMotiveConfig(**config)).start()
        servers.append(server)
        return server

    yield make
    for server in servers:
        server.close()


@pytest.fixture
def make_natnet_source() -> Iterator[Callable[..., MocapSource]]:
    sources: list[MocapSource] = []

    def make(server: FakeMotiveServer, **overrides) -> MocapSource:
        table = {**server.natnet_source_settings(), "connect_timeout_s": 3.0, **overrides}
        source = create_source(parse_source_config(table)).start()
        sources.append(source)
        if not server.config.multicast:
            assert server.wait_for_clients(1, 3.0), "the natnet client never connected to the fake server"
        return source

    yield make
    for source in sources:
        source.close()
