"""Link hosts: the swarm link split over processes that each own a set of drones, over Zenoh.

A link host runs the ordinary in-process :class:`~swarmtouch.links.crazyflie.CrazyflieSwarmLink`
for its drones (one Crazyradio each, in a lab) and speaks to the runtime over Zenoh: per tick one
message per host and kind (setpoints, external positions) with every row of its drones, and back
about 20 times a second one state message (phases, telemetry, counters) that is also its heartbeat.

* :mod:`.wire` - key expressions, message encoding, Zenoh session configs;
* :mod:`.core` - the link host's pure per-tick logic (lost-runtime timer, state period);
* :mod:`.host` - the link-host shell (Zenoh + cflib), ``swarmtouch link-host``;
* :mod:`.remote` - :class:`HostedSwarmLink`, the runtime's side, with ``CrazyflieSwarmLink``'s API.
"""

from swarmtouch.links.crazyflie.hosts.core import LinkHostCore
from swarmtouch.links.crazyflie.hosts.remote import HostedSwarmLink, open_swarm_link

__all__ = ["HostedSwarmLink", "LinkHostCore", "open_swarm_link"]
