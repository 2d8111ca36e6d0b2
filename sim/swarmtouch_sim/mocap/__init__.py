"""A fake OptiTrack Motive server: NatNet 3.x/4.x frames of a simulated scene over loopback UDP.

- :mod:`~swarmtouch_sim.mocap.scene`: the bodies (hand on a trajectory, drones from a callback)
  and how they are measured (noise, dropouts);
- :mod:`~swarmtouch_sim.mocap.natnet_wire`: the NatNet packets, as Motive lays them out;
- :mod:`~swarmtouch_sim.mocap.server`: the server, real-time or stepped by a test.
"""

from swarmtouch_sim.mocap.natnet_wire import SUPPORTED_VERSIONS
from swarmtouch_sim.mocap.scene import Dropout, MocapScene, SceneConfig
from swarmtouch_sim.mocap.server import FakeMotiveConfig, FakeMotiveServer

__all__ = ["Dropout", "FakeMotiveConfig", "FakeMotiveServer", "MocapScene", "SceneConfig", "SUPPORTED_VERSIONS"]
