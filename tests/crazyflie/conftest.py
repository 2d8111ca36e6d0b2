"""Fixtures: simulated swarms on free UDP ports, and real cflib connected to them."""

from __future__ import annotations

import logging
import threading
from typing import Callable, Iterator

import pytest
from cflib.crazyflie import Crazyflie

from swarmtouch_sim.swarm import SimulatedSwarm, SwarmConfig

# cflib warns on every connect that it has no TOC cache directory; that is expected here.
logging.getLogger("cflib.crazyflie.toccache").setLevel(logging.ERROR)


@pytest.fixture(scope="session", autouse=True)
def cflib_drivers() -> None:
    """cflib's drivers, initialised once (as every cflib script does)."""
    from swarmtouch.links.crazyflie import init_cflib_drivers

    init_cflib_drivers()


SwarmFactory = Callable[..., SimulatedSwarm]


@pytest.fixture
def make_swarm() -> Iterator[SwarmFactory]:
    """Start simulated swarms on free ports; all are closed after the test."""
    started: list[SimulatedSwarm] = []

    def make(n_drones: int = 1, *, clock: str = "realtime", **config: object) -> SimulatedSwarm:
        swarm = SimulatedSwarm(SwarmConfig(n_drones=n_drones, base_port=0, **config), clock=clock)
        started.append(swarm.start())
        return swarm

    yield make
    for swarm in started:
        swarm.close()


@pytest.fixture
def connect_cf() -> Iterator[Callable[[str, float], Crazyflie]]:
    """Connect plain cflib ``Crazyflie`` objects and wait for ``fully_connected``."""
    opened: list[Crazyflie] = []

    def connect(uri: str, timeout_s: float = 10.0) -> Crazyflie:
        cf = Crazyflie()
        done = threading.Event()
        failure: list[str] = []
        cf.fully_connected.add_callback(lambda _uri: done.set())
        cf.connection_failed.add_callback(lambda _uri, msg: (failure.append(msg), done.set()))
        cf.open_link(uri)
        opened.append(cf)
        assert done.wait(timeout_s), f"{uri} did not reach fully_connected in {timeout_s} s"
        assert not failure, failure
        return cf

    yield connect
    from swarmtouch.links.crazyflie.connect import close_quietly

    close_quietly(opened)


class PacketsToSimulator:
    """Just enough of cflib's ``Crazyflie`` for its own encoder classes to talk to one drone.

    cflib's ``Commander``, ``HighLevelCommander``, ``Extpos``/``Localization`` and
    ``Supervisor`` build the packets; instead of a radio they go straight into
    ``SimulatedSwarm.inject``, so lockstep dynamics tests run without sockets or threads and
    repeat exactly. (The same packets travel over UDP in the link tests.)
    """

    def __init__(self, swarm: SimulatedSwarm, index: int) -> None:
        from types import SimpleNamespace

        from cflib.crazyflie.commander import Commander
        from cflib.crazyflie.extpos import Extpos
        from cflib.crazyflie.high_level_commander import HighLevelCommander
        from cflib.crazyflie.localization import Localization
        from cflib.crazyflie.supervisor import Supervisor

        self._swarm, self._index = swarm, index
        self.replies: list[bytes] = []
        self.platform = SimpleNamespace(get_protocol_version=lambda: 12)
        self.commander = Commander(self)
        self.high_level_commander = HighLevelCommander(self)
        self.loc = Localization(self)
        self.extpos = Extpos(self)
        self.supervisor = Supervisor(self)

    def send_packet(self, pk, expected_reply=(), resend=False, timeout=0.2) -> None:
        self.replies += self._swarm.inject(self._index, bytes([pk.header]) + bytes(pk.data))

    def add_port_callback(self, port: int, cb: object) -> None:
        """cflib's classes register for replies; the tests read ``replies`` instead."""


@pytest.fixture
def packets_to():
    """``packets_to(swarm, i)``: cflib's encoders wired straight to simulated drone ``i``."""
    return PacketsToSimulator
