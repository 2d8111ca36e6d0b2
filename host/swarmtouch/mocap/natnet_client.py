"""``natnet.NatNetClient`` with the socket handling a flight needs: bound, filtered, quiet.

The ``natnet`` package (0.3) parses NatNet well, but its socket handling does not suit us:

- in unicast its data socket is bound to ``0.0.0.0``, and it accepts packets on both sockets
  from any sender, so any host on the network can inject frames;
- in unicast it sends a keep-alive every time it polls the command socket (about 230 a second
  under our receive loop);
- a multicast join that fails (``local_ip`` is not an address of this machine) surfaces as a
  bare ``OSError: [Errno 19] No such device``;
- it sends its connect request once, so one lost datagram fails the connect.

:class:`FilteringNatNetClient` overrides the two private methods natnet routes all of that
through (``__create_data_socket`` and ``__process_socket``; defining their mangled names in a
subclass overrides them) and keeps everything else; frames of data (protocol 3.0 and later) are
parsed by :mod:`swarmtouch.mocap.natnet_frame` into the same ``natnet.DataFrame``, faster. The overrides are checked
to still exist at construction, so a natnet that renames them fails loudly, not silently open.
"""

from __future__ import annotations

import errno
import math
import socket
import time
from typing import Callable

import natnet
from natnet.packet_buffer import PacketBuffer

from swarmtouch.mocap import natnet_frame
from swarmtouch.mocap.source import MocapConnectError

# Keep-alives in unicast: once a second. Motive drops a unicast client that goes quiet;
# OptiTrack's own NatNet SDK sample client sends one per command-socket receive, which when
# idle is once per receive timeout / 1 s sleep, so 1 Hz is what Motive is known to accept.
KEEPALIVE_PERIOD_S = 1.0

# natnet sends its connect request once; a lost request or reply then fails the whole connect
# timeout. Ask again this often until the server info arrives (Motive answers each one).
CONNECT_RETRY_S = 0.5

_OVERRIDDEN = ("_NatNetClient__create_data_socket", "_NatNetClient__process_socket",
               "_NatNetClient__process_message")


class FilteringNatNetClient(natnet.NatNetClient):
    """A ``natnet.NatNetClient`` that binds to ``local_ip_address``, takes packets only from
    ``server_ip_address``, and sends unicast keep-alives every ``keepalive_period_s``.

    Parameters
    ----------
    on_foreign_packet : callable
        Called with the sender's ``(host, port)`` for every packet dropped because it did not
        come from the server.
    keepalive_period_s : float
        Least time between two keep-alives.
    clock : callable
        Monotonic time [s] for the keep-alive schedule.
    on_bodies : callable, optional
        ``on_bodies(BodyRows)`` for each frame of data (protocol 3.0 and later) instead of natnet's
        frame event: the rigid bodies only (:func:`swarmtouch.mocap.natnet_frame.read_bodies`).
    **client_args
        ``natnet.NatNetClient``'s arguments.
    """

    def __init__(self, *, on_foreign_packet: Callable[[tuple[str, int]], None],
                 keepalive_period_s: float = KEEPALIVE_PERIOD_S,
                 clock: Callable[[], float] = time.monotonic,
                 on_bodies: Callable[[natnet_frame.BodyRows], None] | None = None, **client_args: object) -> None:
        missing = [name for name in _OVERRIDDEN if not hasattr(natnet.NatNetClient, name)]
        if missing:
            raise MocapConnectError(
                f"this natnet version ({getattr(natnet, '__version__', '?')}) no longer has {', '.join(missing)}, "
                "which SwarmTouch overrides to filter senders and pace keep-alives; install natnet 0.3.x "
                "(pip install 'natnet>=0.3,<0.4')"
            )
        super().__init__(**client_args)  # type: ignore[arg-type]
        self._on_foreign_packet = on_foreign_packet
        self._on_bodies = on_bodies
        self._keepalive_period_s = keepalive_period_s
        self._clock = clock
        self._next_keepalive_s = -math.inf
        self._next_connect_s: float | None = None
        self.keepalives_sent = 0
        self.connect_requests = 1  # natnet's own

    # natnet calls self.__create_data_socket(port), i.e. this, from connect().
    def _NatNetClient__create_data_socket(self, port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            if self.use_multicast:
                # Bound to the group (so only its datagrams arrive), joined on local_ip's interface.
                sock.bind((self.multicast_address, port))
                self._join(sock)
            else:
                sock.bind((self.local_ip_address, 0))  # not 0.0.0.0: only Motive's network
        except MocapConnectError:
            sock.close()
            raise
        except OSError as exc:
            sock.close()
            raise natnet.NatNetNetworkError("Data", self.use_multicast, exc) from None
        sock.settimeout(0.0)
        return sock

    def _join(self, sock: socket.socket) -> None:
        group = self.multicast_address
        local = self.local_ip_address
        try:
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                            socket.inet_aton(group) + socket.inet_aton(local))
        except OSError as exc:
            if exc.errno in (errno.ENODEV, errno.EADDRNOTAVAIL):
                raise MocapConnectError(
                    f"cannot join multicast group {group} on local_ip = {local!r}: no network interface of "
                    f"this machine has that address; set mocap.local_ip to this machine's address on "
                    f"Motive's network (see 'ip -4 addr'), or connect to that network; to rehearse "
                    f"without the lab: swarmtouch run --config FILE --sim"
                ) from None
            raise MocapConnectError(
                f"cannot join multicast group {group} on local_ip = {local!r}: {exc.strerror} "
                f"(errno {exc.errno}); check mocap.local_ip and mocap.multicast_address"
            ) from None

    # natnet calls self.__process_socket(...) for every receive, in connect() and update_sync().
    def _NatNetClient__process_socket(self, in_socket: socket.socket, recv_buffer_size: int = 64 * 1024,
                                      send_keep_alive: bool = False) -> bool:
        if self.server_info is None:  # connecting: natnet's loop polls about every 0.1 s
            now = self._clock()
            if self._next_connect_s is None:
                self._next_connect_s = now + CONNECT_RETRY_S
            elif now >= self._next_connect_s:
                self._next_connect_s = now + CONNECT_RETRY_S
                self.send_request(self.NAT_CONNECT)
                self.connect_requests += 1
        if send_keep_alive:
            now = self._clock()
            if now >= self._next_keepalive_s:
                self._next_keepalive_s = now + self._keepalive_period_s
                self.send_request(self.NAT_KEEPALIVE)
                self.keepalives_sent += 1
        try:
            data, sender = in_socket.recvfrom(recv_buffer_size)
        except (BlockingIOError, socket.timeout):
            return False
        if sender[0] != self.server_ip_address:
            self._on_foreign_packet(sender)
            return True  # not the server's: dropped unparsed, but keep draining the socket
        if not data:
            return False
        version = self.protocol_version
        if len(data) >= 4 and data[0] | data[1] << 8 == self.NAT_FRAMEOFDATA and version is not None \
                and version >= natnet_frame.MIN_VERSION:
            # natnet's parse of a 50-body frame took 1.2-1.9 ms, ours a fraction of it (the same
            # DataFrame: swarmtouch.mocap.natnet_frame); natnet's header-size print is skipped.
            if self._on_bodies is not None:  # no object per body or marker (the runtime reads the bodies only)
                self._on_bodies(natnet_frame.read_bodies(memoryview(data)[4:], version))
            else:
                self.on_data_frame_received_event.call(natnet_frame.read_frame(memoryview(data)[4:], version))
            return True
        self._NatNetClient__process_message(PacketBuffer(data))  # type: ignore[attr-defined]
        return True
