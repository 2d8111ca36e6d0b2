"""Crazyflie swarm link on Bitcraze's cflib: connect, check, stream, land safely.

The same code flies real Crazyflies (``radio://...``), CrazySim SITL drones and SwarmTouch's
simulated swarm (``udp://127.0.0.1:19850+i``). Start with :class:`CrazyflieSwarmLink`.
"""

from swarmtouch.links.crazyflie.config import (PreflightError, SwarmConnectError, SwarmLinkConfig,
                                               SwarmLinkError)
from swarmtouch.links.crazyflie.connect import ConnectReport, DroneConnectResult
from swarmtouch.links.crazyflie.drone import DroneCounters, Telemetry
from swarmtouch.links.crazyflie.swarm_link import (CrazyflieSwarmLink, LinkLostEvent,
                                                   init_cflib_drivers)
from swarmtouch.links.crazyflie.toc_cache import TocCacheRefused

from swarmtouch.links.crazyflie.hosts.remote import HostedSwarmLink, open_swarm_link

__all__ = ["ConnectReport", "CrazyflieSwarmLink", "HostedSwarmLink", "DroneConnectResult", "DroneCounters",
           "LinkLostEvent", "PreflightError", "SwarmConnectError", "SwarmLinkConfig",
           "SwarmLinkError", "Telemetry", "TocCacheRefused", "init_cflib_drivers", "open_swarm_link"]
