"""A simulated Crazyflie swarm that real, unmodified cflib flies over UDP.

Drone ``i`` answers on ``udp://HOST:BASE_PORT+i`` (CrazySim's convention, base 19850). Inside,
each drone runs a model of the Crazyflie firmware's commander, high-level planner, PID cascade
and supervisor on vectorised rigid-body dynamics.

Main entry points: :class:`SimulatedSwarm` (start, fly, read :meth:`SimulatedSwarm.states`),
:class:`SwarmConfig` (what to simulate), :class:`SwarmState` / :class:`DroneState` (the truth).
"""

from swarmtouch_sim.swarm.config import CRAZYSIM_BASE_PORT, SwarmConfig
from swarmtouch_sim.swarm.model import CollisionEvent
from swarmtouch_sim.swarm.simulator import DroneCounters, SimulatedSwarm
from swarmtouch_sim.swarm.state import DroneState, SwarmState
from swarmtouch_sim.swarm.truth_stream import TruthSample, TruthSender, decode_truth, encode_truth

__all__ = ["CRAZYSIM_BASE_PORT", "CollisionEvent", "DroneCounters", "DroneState",
           "SimulatedSwarm", "SwarmConfig", "SwarmState", "TruthSample", "TruthSender",
           "decode_truth", "encode_truth"]
