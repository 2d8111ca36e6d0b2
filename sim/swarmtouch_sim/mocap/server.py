"""A fake OptiTrack Motive: streams NatNet frames of a :class:`MocapScene` over real UDP.

It behaves towards clients as Motive does:

- a command socket (Motive's 1510) answers ``NAT_CONNECT`` with the server info, model
  definition requests, frame requests, echo (clock sync) requests, and string commands
  (``Bitstream,X.Y`` switches the stream version in unicast, as Motive 3 allows);
- frames leave from the data socket (Motive's 1511): in multicast to the group and data port,
  in unicast to every client that connected, at the address its requests came from; unicast
  clients that send nothing (no keep-alive) for ``client_timeout_s`` are dropped;
- frame numbers count up at the frame rate; a frame's timestamp is its scene time.

Frames are paced in real time by a thread, or, with ``realtime = False``, emitted only when a
test calls :meth:`FakeMotiveServer.step`, so the test decides what time it is.
"""

from __future__ import annotations

import logging
import socket
import struct
import threading
import time
from dataclasses import dataclass

from swarmtouch_sim.mocap import natnet_wire as wire
from swarmtouch_sim.mocap.scene import MocapScene

log = logging.getLogger(__name__)

COMMAND_POLL_S = 0.1
MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 1000.0
# When the pacing thread falls this many periods behind (a stalled machine), it skips the
# missed frames, as a real system's frames would be lost, instead of bursting them out late.
MAX_CATCH_UP_PERIODS = 2

# String commands Motive accepts that change nothing a stream client can see.
ACCEPTED_COMMANDS = (
    "TimelinePlay", "TimelineStop", "SetPlaybackCurrentFrame", "SetPlaybackStartFrame", "SetPlaybackStopFrame",
    "SetPlaybackLooping", "StartRecording", "StopRecording", "LiveMode", "EditMode", "SetRecordTakeName",
    "SetCurrentSession", "CurrentMode", "SetProperty", "GetProperty", "EnableAsset", "DisableAsset",
)


@dataclass(frozen=True)
class FakeMotiveConfig:
    """Settings of the fake Motive server.

    Attributes
    ----------
    natnet_version : (int, int)
        NatNet stream version: (3, 0), (3, 1), (4, 0) or (4, 1).
    rate_hz : float
        Frame rate [Hz]; real systems stream 80-240 Hz (Motive's default is 120).
    multicast : bool
        Stream to ``multicast_address`` instead of to each connected client.
    host : str
        Address to serve on (and the interface multicast leaves from).
    command_port, data_port : int
        0 picks a free port (tests); Motive uses 1510 and 1511.
    multicast_address : str
    stream_markers : bool
        Also stream every body's markers (marker sets and labeled markers), as Motive does.
    realtime : bool
        Pace frames with a thread; False: frames only on :meth:`FakeMotiveServer.step`.
    client_timeout_s : float
        Unicast clients silent for longer than this stop receiving frames [s].
    clock_hz : int
        Frequency of the high-resolution clock the frame stamps count in.
    app_name : str
        Application name in the server info.
    modeldef_delay_s : float
        Answer model-definition requests this late (frames stream meanwhile), as a busy Motive
        or a lossy network may [s].
    lose_connects : int
        Ignore this many connect requests first, as if they were lost on the network.
    """

    natnet_version: tuple[int, int] = (4, 1)
    rate_hz: float = 120.0
    multicast: bool = False
    host: str = "127.0.0.1"
    command_port: int = 0
    data_port: int = 0
    multicast_address: str = "239.255.42.99"
    stream_markers: bool = True
    realtime: bool = True
    client_timeout_s: float = 10.0
    clock_hz: int = 10_000_000
    app_name: str = "Motive"
    modeldef_delay_s: float = 0.0
    lose_connects: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.modeldef_delay_s <= 60.0:
            raise ValueError(f"modeldef_delay_s = {self.modeldef_delay_s}: must be in [0, 60] s")
        object.__setattr__(self, "natnet_version", wire.check_version(self.natnet_version))
        if not MIN_RATE_HZ <= self.rate_hz <= MAX_RATE_HZ:
            raise ValueError(f"rate_hz = {self.rate_hz}: must be in [{MIN_RATE_HZ}, {MAX_RATE_HZ}] Hz")
        if self.multicast and self.data_port == 0:
            # A multicast client must know the data port in advance; pick one now so it can.
            object.__setattr__(self, "data_port", free_udp_port(self.host))


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that is free on ``host`` right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind((host, 0))
        return probe.getsockname()[1]


@dataclass
class _Client:
    address: tuple[str, int]
    last_heard_s: float


@dataclass(frozen=True)
class ServerStats:
    """Counters of a fake Motive server."""

    frames_sent: int
    frames_skipped: int
    datagrams_sent: int
    send_errors: int
    requests: dict[str, int]
    clients: int
    frames_failed: int = 0


class FakeMotiveServer:
    """Stream a :class:`MocapScene` as NatNet, unicast or multicast, until closed.

    Parameters
    ----------
    scene : MocapScene
    config : FakeMotiveConfig, optional

    Examples
    --------
    >>> from swarmtouch.mocap.trajectory import SweepTrajectory
    >>> server = FakeMotiveServer(MocapScene(SweepTrajectory()), FakeMotiveConfig()).start()
    >>> server.natnet_source_settings()["command_port"] > 0
    True
    >>> server.close()
    """

    def __init__(self, scene: MocapScene, config: FakeMotiveConfig | None = None) -> None:
        self.scene = scene
        self.config = config or FakeMotiveConfig()
        self._version = self.config.natnet_version
        self._lock = threading.Lock()
        self._clients: dict[tuple[str, int], _Client] = {}
        self._ever_connected: set[tuple[str, int]] = set()
        self._client_joined = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._frame_index = 0
        self._last_frame_packet: bytes | None = None
        self._frames_sent = 0
        self._frames_skipped = 0
        self._frames_failed = 0
        self._datagrams = 0
        self._send_errors = 0
        self._requests: dict[str, int] = {}
        self._start_mono = time.monotonic()
        self._command: socket.socket | None = None
        self._data: socket.socket | None = None
        self._step_lock = threading.Lock()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "FakeMotiveServer":
        """Bind the sockets and start serving (and streaming, in real-time mode)."""
        cfg = self.config
        # Data first: a data port chosen in advance must not be taken by the command socket's
        # free-port pick.
        self._data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._data.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._data.bind((cfg.host, cfg.data_port))
        self._command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._command.bind((cfg.host, cfg.command_port))
        self._command.settimeout(COMMAND_POLL_S)
        if cfg.multicast:
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(cfg.host))
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        self._start_mono = time.monotonic()
        self._spawn(self._serve_commands, "fake-motive-commands")
        if cfg.realtime:
            self._spawn(self._stream, "fake-motive-stream")
        return self

    def _spawn(self, target, name: str) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    def close(self) -> None:
        """Stop streaming and serving; close the sockets. Idempotent."""
        self._stop.set()
        for thread in self._threads:
            thread.join(2.0)
        self._threads.clear()
        for sock in (self._command, self._data):
            if sock is not None:
                sock.close()
        self._command = self._data = None

    def __enter__(self) -> "FakeMotiveServer":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ info
    @property
    def command_port(self) -> int:
        """The command port actually bound."""
        assert self._command is not None, "start() the server first"
        return self._command.getsockname()[1]

    @property
    def data_port(self) -> int:
        """The data port actually bound."""
        assert self._data is not None, "start() the server first"
        return self._data.getsockname()[1]

    @property
    def natnet_version(self) -> tuple[int, int]:
        """The NatNet version streamed now (a client may have switched it)."""
        return self._version

    @property
    def frame_number(self) -> int:
        """Number of the next frame to be sent."""
        return self._frame_index

    def natnet_source_settings(self) -> dict:
        """The ``[mocap]`` settings a SwarmTouch ``natnet`` source needs to receive this server."""
        cfg = self.config
        return {
            "type": "natnet",
            "server_ip": cfg.host,
            "local_ip": cfg.host,
            "multicast": cfg.multicast,
            "multicast_address": cfg.multicast_address,
            "command_port": self.command_port,
            "data_port": self.data_port,
        }

    def stats(self) -> ServerStats:
        """A snapshot of the server's counters."""
        with self._lock:
            return ServerStats(
                self._frames_sent, self._frames_skipped, self._datagrams, self._send_errors,
                dict(self._requests), len(self._clients), self._frames_failed,
            )

    def wait_for_clients(self, count: int = 1, timeout_s: float = 5.0) -> bool:
        """Wait until ``count`` unicast clients have connected; True if they did in time."""
        deadline = time.monotonic() + timeout_s
        with self._client_joined:
            while len(self._clients) < count:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._client_joined.wait(remaining)
            return True

    # ------------------------------------------------------------------ frames
    def step(self, count: int = 1) -> int:
        """Emit the next ``count`` frames now (stepped mode); returns the last frame's number.

        Frame ``k`` shows the scene at ``t = k / rate_hz``, however fast the steps come.
        """
        if self.config.realtime:
            raise RuntimeError("step() drives a server created with realtime=False")
        last = -1
        for _ in range(count):
            last = self._emit_next()
        return last

    def _emit_next(self) -> int:
        with self._step_lock:
            index = self._frame_index
            self._frame_index += 1
        t_s = index / self.config.rate_hz
        packet = self._build_frame(index, t_s)
        self._send_frame(packet)
        return index

    def _ticks(self, mono_s: float) -> int:
        return int(mono_s * self.config.clock_hz)

    def _build_frame(self, index: int, t_s: float) -> bytes:
        bodies, models_changed = self.scene.sample(t_s, with_markers=self.config.stream_markers)
        now_mono = time.monotonic()
        wall = time.time()
        stamps = wire.FrameStamps(
            timestamp_s=t_s,
            camera_mid_exposure_ticks=self._ticks(now_mono),
            data_received_ticks=self._ticks(now_mono),
            transmit_ticks=self._ticks(time.monotonic()),
            precision_s=int(wall) & 0xFFFFFFFF,
            precision_frac=int((wall % 1.0) * 2**32) & 0xFFFFFFFF,
        )
        return wire.encode_frame(
            index, bodies, stamps, natnet_version=self._version,
            marker_sets=self.config.stream_markers, models_changed=models_changed,
        )

    def _destinations(self) -> list[tuple[str, int]]:
        cfg = self.config
        if cfg.multicast:
            return [(cfg.multicast_address, self.data_port)]
        now = time.monotonic()
        with self._lock:
            for address, client in list(self._clients.items()):
                if now - client.last_heard_s > cfg.client_timeout_s:
                    del self._clients[address]
                    log.info("fake Motive: dropped silent unicast client %s:%d", *address)
            return list(self._clients)

    def _send_frame(self, packet: bytes) -> None:
        self._last_frame_packet = packet
        sent = errors = 0
        data = self._data
        if data is None:
            return
        for address in self._destinations():
            try:
                data.sendto(packet, address)
                sent += 1
            except OSError as exc:
                errors += 1
                log.debug("fake Motive: send to %s failed: %s", address, exc)
        with self._lock:
            self._frames_sent += 1
            self._datagrams += sent
            self._send_errors += errors

    def _stream(self) -> None:
        period = 1.0 / self.config.rate_hz
        start = time.monotonic()
        while not self._stop.is_set():
            due = start + self._frame_index * period
            delay = due - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
                continue
            behind = int(-delay / period)
            if behind > MAX_CATCH_UP_PERIODS:
                with self._step_lock:
                    self._frame_index += behind
                with self._lock:
                    self._frames_skipped += behind
                continue
            try:
                self._emit_next()
            except Exception:  # one unbuildable frame must not end the stream for good
                with self._lock:
                    self._frames_failed += 1
                    first = self._frames_failed == 1
                if first:
                    log.exception("fake Motive: could not build a frame; skipping it (and any "
                                  "more that fail, counted in stats().frames_failed)")

    # ------------------------------------------------------------------ commands
    def _count(self, name: str) -> None:
        with self._lock:
            self._requests[name] = self._requests.get(name, 0) + 1

    def _serve_commands(self) -> None:
        sock = self._command
        assert sock is not None
        while not self._stop.is_set():
            try:
                data, address = sock.recvfrom(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            try:
                reply = self._handle(data, address)
            except ValueError as exc:
                self._count("malformed")
                log.debug("fake Motive: malformed request from %s: %s", address, exc)
                continue
            if reply is not None:
                try:
                    sock.sendto(reply, address)
                except OSError as exc:
                    log.debug("fake Motive: reply to %s failed: %s", address, exc)
            if data[:2] == struct.pack("<H", wire.NAT_CONNECT) and reply is not None and not self.config.multicast:
                self._register(address)

    def _send_later(self, reply: bytes, address: tuple[str, int], delay_s: float) -> None:
        def send() -> None:
            if self._stop.wait(delay_s) or self._command is None:
                return
            try:
                self._command.sendto(reply, address)
            except OSError as exc:
                log.debug("fake Motive: delayed reply to %s failed: %s", address, exc)

        threading.Thread(target=send, name="fake-motive-delayed-reply", daemon=True).start()

    def _register(self, address: tuple[str, int]) -> None:
        # After the server-info reply went out, so that a client never sees a frame before it
        # knows the stream version.
        with self._client_joined:
            self._ever_connected.add(address)
            self._clients[address] = _Client(address, time.monotonic())
            self._client_joined.notify_all()

    def _touch(self, address: tuple[str, int]) -> None:
        with self._lock:
            client = self._clients.get(address)
            if client is not None:
                client.last_heard_s = time.monotonic()

    def _handle(self, data: bytes, address: tuple[str, int]) -> bytes | None:
        message_id, payload = wire.split_packet(data)
        self._touch(address)
        if message_id == wire.NAT_CONNECT:
            self._count("connect")
            if self._requests["connect"] <= self.config.lose_connects:
                return None
            return wire.encode_server_info(
                natnet_version=self._version, app_name=self.config.app_name, clock_hz=self.config.clock_hz,
                data_port=self.data_port, multicast=self.config.multicast,
                multicast_address=self.config.multicast_address,
            )
        if message_id == wire.NAT_KEEPALIVE:
            self._count("keepalive")
            if not self.config.multicast and address in self._ever_connected and address not in self._clients:
                self._register(address)  # a client that went quiet too long and came back
            return None  # Motive does not answer keep-alives
        if message_id == wire.NAT_REQUEST_MODELDEF:
            self._count("modeldef")
            reply = wire.encode_model_def(
                self.scene.models(), natnet_version=self._version, marker_sets=self.config.stream_markers
            )
            if self.config.modeldef_delay_s > 0.0:
                self._send_later(reply, address, self.config.modeldef_delay_s)
                return None
            return reply
        if message_id == wire.NAT_REQUEST_FRAMEOFDATA:
            self._count("frame")
            return self._last_frame_packet
        if message_id == wire.NAT_ECHOREQUEST:
            self._count("echo")
            return wire.encode_echo_response(payload, self._ticks(time.monotonic()))
        if message_id == wire.NAT_DISCONNECT:
            self._count("disconnect")
            with self._lock:
                self._clients.pop(address, None)
            return None
        if message_id == wire.NAT_REQUEST:
            self._count("command")
            return self._command_reply(payload.split(b"\0", 1)[0].decode("utf-8", "replace"))
        self._count("unrecognized")
        return wire.encode_unrecognized()

    def _command_reply(self, command: str) -> bytes:
        name, _, argument = command.partition(",")
        if name == "Bitstream":
            if not argument:
                return wire.encode_response_text(f"Bitstream,{self._version[0]}.{self._version[1]}")
            try:
                major, minor = (int(part) for part in argument.split(".")[:2])
                version = wire.check_version((major, minor))
            except ValueError:
                return wire.encode_response(-1)
            if self.config.multicast:
                return wire.encode_response(-1)  # Motive changes the bitstream only for unicast
            self._version = version
            return wire.encode_response(0)
        if name in ACCEPTED_COMMANDS:
            return wire.encode_response(0)
        return wire.encode_response(-1)
