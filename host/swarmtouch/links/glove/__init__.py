"""The glove link: the host's side of the glove protocol (protocol/swarmtouch.toml).

- :mod:`~swarmtouch.links.glove.link`: :class:`GloveLink`, the non-blocking link the runtime holds
  (the shell: threads, transport, callbacks);
- :mod:`~swarmtouch.links.glove.session` and :mod:`~swarmtouch.links.glove.session_types`:
  :class:`GloveSession`, the protocol's pure core (no threads, no I/O, the clock given);
- :mod:`~swarmtouch.links.glove.commands`: command handles, results and outcomes;
- :mod:`~swarmtouch.links.glove.config`: the ``[glove]`` table;
- :mod:`~swarmtouch.links.glove.transports`: the transport interface, the serial transport and
  the registry of transports (``TRANSPORT_TYPES``); :mod:`~swarmtouch.links.glove.errors`: the errors;
- :mod:`~swarmtouch.links.glove.xbee` and :mod:`~swarmtouch.links.glove.xbee_serial_iface`: the
  XBee transport on digi-xbee;
- :mod:`~swarmtouch.links.glove.patterns`: pattern names and custom pattern files;
- :mod:`~swarmtouch.links.glove.supply`: the glove's supply-voltage warnings;
- :mod:`~swarmtouch.links.glove.counters`: the link's counters.
"""
