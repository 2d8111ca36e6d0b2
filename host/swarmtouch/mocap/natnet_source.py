"""OptiTrack Motive over NatNet, through the ``natnet`` package (PyPI), unicast or multicast.

How this uses the client, and why:

- ``natnet.NatNetClient`` does the connect handshake and parses frames and model definitions
  (NatNet 2.0 to 4.1). We drive it with ``update_sync()`` from our own receive thread, woken by
  ``select`` on its two sockets, instead of its ``run_async()``: there an exception while
  parsing one bad packet ends its thread silently, here it is counted as a decode error and
  reception goes on.
- Frames carry rigid-body ids only; names come from the model definitions. We request them at
  connect and again (at most once per ``modeldef_retry_s``) whenever a frame holds an id we do
  not know. We do not rely on the frame's "tracked models changed" flag, because ``natnet``
  does not read NatNet 4.x's precision timestamp and so decodes that flag from the wrong bytes
  on every 4.x stream.
- Sockets, sender filtering and keep-alives are :class:`FilteringNatNetClient`'s: bound to
  ``local_ip``, packets from any host but ``server_ip`` dropped and counted
  (``stats().foreign_packets``), unicast keep-alives once a second.
- Frames that arrive before the first model definitions cannot be named: they are held (the
  newest one) and published once the definitions are in, never as frames with every body
  missing.
- Motive's default world is y-up; ours is z-up. Set Motive's streaming "Up Axis" to Z (as
  Crazyswarm does), or set ``up_axis = "y"`` here to convert.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Literal

import natnet

from swarmtouch.mocap.config import require
from swarmtouch.mocap.frame import BodyPose, MocapFrame, pose_is_finite
from swarmtouch.mocap.natnet_client import FilteringNatNetClient
from swarmtouch.mocap.natnet_frame import BodyRows, body_rows
from swarmtouch.mocap.quat import y_up_to_z_up
from swarmtouch.mocap.source import Clock, MocapConnectError, MocapSource
from swarmtouch.paramsets import check_ranges, ranged

log = logging.getLogger(__name__)

# Receive buffer asked for on the client's sockets (the kernel caps it at net.core.rmem_max):
# the default holds only a few dozen small datagrams, which a stall of this process overflows.
RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024

# How often the receive thread wakes when no packet comes, to check for stop and (unicast)
# let the client send its keep-alive.
IDLE_WAKE_S = 0.1
# Distinct foreign senders warned about by name (then only counted).
MAX_FOREIGN_WARNINGS = 8
# Undecodable packets logged one by one (then only counted).
MAX_DECODE_WARNINGS = 3


def _valid_ipv4(text: str) -> bool:
    try:
        socket.inet_aton(text)
    except OSError:
        return False
    return text.count(".") == 3


@dataclass(frozen=True)
class NatNetConfig:
    """Settings of the ``natnet`` source (``[mocap]`` with ``type = "natnet"``).

    Attributes
    ----------
    server_ip : str
        Address of the Motive PC; packets from any other sender are dropped and counted.
    local_ip : str
        This machine's address on the network Motive streams to (multicast is joined there;
        unicast sockets are bound to it).
    multicast : bool
        Must match Motive's streaming "Transmission Type" (Multicast is Motive's default).
    multicast_address : str
        Motive's multicast group.
    command_port, data_port : int
        Motive's command and data ports (1510 and 1511 unless changed in Motive).
    connect_timeout_s : float
        How long to wait for Motive's server info and model definitions.
    up_axis : "z" or "y"
        Motive's streaming up axis; ``"y"`` converts to our z-up world.
    modeldef_retry_s : float
        Least time between two model-definition requests for unknown rigid-body ids.
    """

    server_ip: str = "127.0.0.1"
    local_ip: str = "127.0.0.1"
    multicast: bool = True
    multicast_address: str = "239.255.42.99"
    command_port: int = 1510
    data_port: int = 1511
    connect_timeout_s: float = ranged(5.0, gt=0, le=600)
    up_axis: Literal["z", "y"] = "z"
    modeldef_retry_s: float = ranged(1.0, gt=0, le=60)

    def __post_init__(self) -> None:
        for name in ("server_ip", "local_ip", "multicast_address"):
            value = getattr(self, name)
            require(_valid_ipv4(value), f"{name}: must be an IPv4 address like 192.168.1.10, got {value!r}")
        first_octet = int(self.multicast_address.split(".")[0])
        require(
            224 <= first_octet <= 239,
            f"multicast_address: must be a multicast group (224.0.0.0-239.255.255.255), got {self.multicast_address!r}",
        )
        for name in ("command_port", "data_port"):
            value = getattr(self, name)
            require(0 < value < 65536, f"{name}: must be a UDP port, 1-65535, got {value!r}")
        check_ranges(self)


class NatNetSource(MocapSource):
    """Rigid bodies streamed by OptiTrack Motive (or the SwarmTouch fake Motive server).

    Parameters
    ----------
    config : NatNetConfig
    clock : callable, optional
        Local clock for arrival stamps.
    """

    kind = "natnet"
    config_class = NatNetConfig

    def __init__(self, config: NatNetConfig, *, clock: Clock = time.monotonic) -> None:
        super().__init__(clock=clock)
        self.config = config
        self._client: natnet.NatNetClient | None = None
        self._names: dict[int, str] = {}
        self._names_lock = threading.Lock()
        self._unknown_ids: set[int] = set()
        self._last_modeldef_request = -math.inf
        self._modeldefs_received = 0
        self._held: tuple[BodyRows, float] | None = None  # newest frame before the definitions
        self._foreign_senders: set[tuple[str, int]] = set()
        self._sockets: list[socket.socket] = []

    # ------------------------------------------------------------------ info
    @property
    def server_info(self) -> "natnet.ServerInfo | None":
        """What Motive said about itself at connect (application, versions), or None."""
        return None if self._client is None else self._client.server_info

    @property
    def body_names(self) -> dict[int, str]:
        """Rigid-body names by NatNet id, from the latest model definitions."""
        with self._names_lock:
            return dict(self._names)

    def describe(self) -> str:
        cfg = self.config
        mode = f"multicast {cfg.multicast_address}:{cfg.data_port}" if cfg.multicast else "unicast"
        text = f"natnet {cfg.server_ip}:{cfg.command_port} {mode}"
        info = self.server_info
        if info is not None:
            text += f" ({info.application_name} {info.server_version}, NatNet {info.nat_net_protocol_version})"
        return text

    # ------------------------------------------------------------------ MocapSource
    def _connect(self) -> None:
        cfg = self.config
        client = FilteringNatNetClient(
            on_foreign_packet=self._on_foreign_packet,
            server_ip_address=cfg.server_ip,
            local_ip_address=cfg.local_ip,
            multicast_address=cfg.multicast_address,
            command_port=cfg.command_port,
            data_port=cfg.data_port,
            use_multicast=cfg.multicast,
            on_bodies=self._on_bodies,
        )
        client.on_data_frame_received_event.handlers.append(self._on_frame)  # frames older than NatNet 3.0
        client.on_data_description_received_event.handlers.append(self._on_model_def)
        mode = "multicast" if cfg.multicast else "unicast"
        try:
            client.connect(timeout=cfg.connect_timeout_s)
        except TimeoutError:
            raise MocapConnectError(
                f"no answer from Motive at {cfg.server_ip}:{cfg.command_port} within {cfg.connect_timeout_s} s. "
                f"Check that Motive runs with streaming (Broadcast Frame Data) on, that its command port is "
                f"{cfg.command_port}, that a firewall lets UDP through, and that local_ip = {cfg.local_ip!r} "
                f"is this machine's address on Motive's network"
            ) from None
        except natnet.NatNetNetworkError as exc:
            raise MocapConnectError(
                f"cannot open NatNet {mode} sockets on {cfg.local_ip}: {exc.inner_error}. Check that local_ip is an "
                f"address of this machine, that data port {cfg.data_port} is free, and that Motive's "
                f"Transmission Type is {mode}"
            ) from None
        self._client = client
        self._sockets = self._client_sockets(client)
        self._request_model_def(force=True)
        deadline = time.monotonic() + cfg.connect_timeout_s
        while self._modeldefs_received == 0:
            if time.monotonic() > deadline:
                client.shutdown()
                raise MocapConnectError(
                    f"Motive at {cfg.server_ip}:{cfg.command_port} answered but sent no model definitions within "
                    f"{cfg.connect_timeout_s} s; check that streaming of rigid bodies is enabled in Motive"
                )
            self._pump(timeout_s=0.05)
            self._request_model_def()

    def _receive(self, stop: threading.Event) -> None:
        while not stop.is_set():
            self._pump(timeout_s=IDLE_WAKE_S)
            if self._unknown_ids:
                self._request_model_def()

    def _interrupt(self) -> None:
        # update_sync() drains the sockets before it returns, which under a flood of frames is
        # never; closing the sockets under it ends it.
        self._disconnect()

    def _disconnect(self) -> None:
        if self._client is not None:
            self._client.shutdown()

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _client_sockets(client: natnet.NatNetClient) -> list[socket.socket]:
        # natnet keeps its sockets private; we need them only to sleep until a packet comes.
        # If a future natnet renames them, fall back to short polling rather than fail.
        sockets = [getattr(client, "_NatNetClient__data_socket", None), getattr(client, "_NatNetClient__command_socket", None)]
        if all(isinstance(s, socket.socket) for s in sockets):
            for sock in sockets:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)  # type: ignore[union-attr]
            return sockets  # type: ignore[return-value]
        log.warning("natnet client internals changed; polling its sockets every millisecond instead")
        return []

    def _pump(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for packets, then let the client process all that are queued."""
        if self._sockets:
            try:
                select.select(self._sockets, [], [], timeout_s)
            except (OSError, ValueError):  # a socket closed under us: close() is in progress
                return
        else:
            time.sleep(0.001)
        try:
            self._client.update_sync()  # type: ignore[union-attr]
        except Exception as exc:  # a packet the client cannot parse: count it, keep receiving
            if self._stop.is_set():
                return  # the sockets were closed under the client on purpose
            self._count_decode_error()
            errors = self.stats().decode_errors
            if errors <= MAX_DECODE_WARNINGS:  # a stream of bad packets must not flood the log
                more = "; further ones are only counted (stats().decode_errors)" if errors == MAX_DECODE_WARNINGS else ""
                log.warning("natnet could not decode a packet from %s: %s: %s%s", self.config.server_ip,
                            type(exc).__name__, exc, more)

    def _request_model_def(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._last_modeldef_request >= self.config.modeldef_retry_s:
            self._last_modeldef_request = now
            try:
                self._client.request_modeldef()  # type: ignore[union-attr]
            except OSError as exc:
                log.warning("natnet: model definition request failed: %s", exc)

    @property
    def keepalives_sent(self) -> int:
        """Unicast keep-alives sent to Motive so far."""
        return 0 if self._client is None else self._client.keepalives_sent

    def _on_foreign_packet(self, sender: tuple[str, int]) -> None:
        self._count_foreign_packet()
        if sender not in self._foreign_senders and len(self._foreign_senders) < MAX_FOREIGN_WARNINGS:
            self._foreign_senders.add(sender)
            log.warning("natnet: dropping packets from %s:%d, which is not server_ip %s (counted in "
                        "stats().foreign_packets); if that host is your Motive, set mocap.server_ip to it",
                        sender[0], sender[1], self.config.server_ip)

    def _on_model_def(self, descriptions: "natnet.DataDescriptions") -> None:
        names = {rb.id_num: rb.name for rb in descriptions.rigid_bodies if rb.name is not None}
        with self._names_lock:
            self._names = names
        self._unknown_ids.difference_update(names)
        self._modeldefs_received += 1
        held, self._held = self._held, None
        if held is not None:
            self._on_bodies(*held)

    def _on_frame(self, data: "natnet.DataFrame", arrival_s: float | None = None) -> None:
        self._on_bodies(body_rows(data), arrival_s)

    def _on_bodies(self, data: BodyRows, arrival_s: float | None = None) -> None:
        if arrival_s is None:
            arrival_s = self._clock()
        if self._modeldefs_received == 0:
            self._held = (data, arrival_s)  # ids without names yet: hold, do not publish as missing
            return
        convert = self.config.up_axis == "y"
        bodies: dict[str, BodyPose] = {}
        names = self._names
        for row in data.rows:
            name = names.get(row[0])
            if name is None:
                self._unknown_ids.add(row[0])
                continue
            pos, quat = row[1:4], row[4:8]
            if convert:
                pos, quat = y_up_to_z_up(pos, quat)  # type: ignore[arg-type]
                valid = row[8] and pose_is_finite(pos, quat)  # type: ignore[arg-type]
            else:
                # NatNet's values are float32: their sum cannot overflow a float64, so it is finite
                # exactly when every one of them is (pose_is_finite's answer, without its generators).
                valid = row[8] and math.isfinite(pos[0] + pos[1] + pos[2] + quat[0] + quat[1] + quat[2] + quat[3])
            bodies[name] = BodyPose(pos, quat, valid)  # type: ignore[arg-type]
        self._publish(MocapFrame(data.frame_number, data.timestamp_s, bodies), arrival_s)
