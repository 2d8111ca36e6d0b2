"""The formation controller: a pure core with no threads and no I/O, stepped once per 80 Hz tick.

Modules, from the hand in to the goals out:

- :mod:`~swarmtouch.controller.hand_velocity`: the hand's pose and its filtered velocity;
- :mod:`~swarmtouch.controller.kinematic_filter`: the constant-velocity Kalman filter it uses;
- :mod:`~swarmtouch.controller.formation`: the formation graph (links from the hand to each drone),
  read from TOML by :mod:`~swarmtouch.controller.formation_config`;
- :mod:`~swarmtouch.controller.impedance`: the discrete mass-spring-damper per link (eq. 1-4);
- :mod:`~swarmtouch.controller.goals`: how impedance deflections and offsets make the goals;
- :mod:`~swarmtouch.controller.safety`: the geofence, separation and step guards on the goals;
- :mod:`~swarmtouch.controller.classifier`: the formation's shape and trend, for the glove's patterns;
- :mod:`~swarmtouch.controller.formation_controller`: :class:`FormationController`, the tick that
  ties them together, and its config loader.
"""
