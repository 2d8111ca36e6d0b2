"""NatNet packets as OptiTrack Motive sends them, for protocol versions 3.0, 3.1, 4.0 and 4.1.

Layouts follow NaturalPoint's NatNet SDK (its ``NatNetTypes.h`` and the SDK's Python sample
client ``NatNetClient.py``), not any one client library, so that every client that reads real
Motive reads this:

- every packet: ``uint16 message id, uint16 payload bytes``, little-endian;
- server info (reply to ``NAT_CONNECT``): ``sSender_Server``, 279 bytes: app name (256), app
  version (4), NatNet version (4), high-resolution clock frequency (uint64), data port (uint16),
  is-multicast (1), multicast group (4);
- frame of data: prefix, marker sets, legacy markers, rigid bodies, skeletons, assets (4.1+),
  labeled markers, force plates, devices, suffix. From 4.1 each section's count is followed by
  its size in bytes. The suffix has timecodes, the frame timestamp (double), three
  high-resolution stamps (uint64 clock ticks), from 4.0 the precision (PTP) timestamp
  (uint32 seconds, uint32 fraction), the frame flags (bit 0 recording, bit 1 tracked models
  changed), and a 4-byte end-of-data tag that NatNet's own C library reads;
- model definitions: a count, then (type, [4.1+ size], description) per data set.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_ECHOREQUEST = 12
NAT_ECHORESPONSE = 13
NAT_UNRECOGNIZED_REQUEST = 100

DATASET_MARKER_SET = 0
DATASET_RIGID_BODY = 1

MAX_NAME_BYTES = 256
# Largest UDP payload over IPv4; Motive's frames must fit one datagram.
MAX_DATAGRAM_BYTES = 65507

SUPPORTED_VERSIONS: tuple[tuple[int, int], ...] = ((3, 0), (3, 1), (4, 0), (4, 1))

# The Motive release that streams each NatNet version, for the server-info packet.
MOTIVE_VERSION_FOR = {(3, 0): (2, 1, 0, 0), (3, 1): (2, 3, 0, 0), (4, 0): (3, 0, 0, 0), (4, 1): (3, 1, 0, 0)}

RIGID_BODY_TRACKING_VALID = 0x01
FRAME_TRACKED_MODELS_CHANGED = 0x02
# Labeled-marker flags: point-cloud solved and belongs to a model.
LABELED_MARKER_PARAMS = 0x02 | 0x08
MARKER_SIZE_M = 0.014

_HEADER = struct.Struct("<HH")
_I32 = struct.Struct("<i")
_RIGID_BODY = struct.Struct("<i3f4ffh")
_VEC3 = struct.Struct("<3f")
_LABELED_MARKER = struct.Struct("<i3ffhf")
_SERVER_INFO_TAIL = struct.Struct("<QH?4B")
_SUFFIX_3 = struct.Struct("<IIdQQQ")
_PRECISION_STAMP = struct.Struct("<II")
_SUFFIX_END = struct.Struct("<hi")


def check_version(version: tuple[int, int]) -> tuple[int, int]:
    """Return ``version`` if this encoder speaks it.

    Raises
    ------
    ValueError
        Naming the supported versions.
    """
    version = (int(version[0]), int(version[1]))
    if version not in SUPPORTED_VERSIONS:
        known = ", ".join(f"{a}.{b}" for a, b in SUPPORTED_VERSIONS)
        raise ValueError(f"NatNet {version[0]}.{version[1]} is not supported by the fake Motive server; use {known}")
    return version


def _has_sizes(version: tuple[int, int]) -> bool:
    return version >= (4, 1)


def _cstr(text: str) -> bytes:
    return text.encode("utf-8") + b"\0"


def packet(message_id: int, payload: bytes) -> bytes:
    """A complete NatNet packet: header plus ``payload``."""
    if len(payload) > MAX_DATAGRAM_BYTES - _HEADER.size:
        raise ValueError(f"NatNet payload of {len(payload)} bytes does not fit one UDP datagram")
    return _HEADER.pack(message_id, len(payload)) + payload


def split_packet(data: bytes) -> tuple[int, bytes]:
    """``(message id, payload)`` of a received packet.

    Raises
    ------
    ValueError
        If the packet is shorter than its header or than the payload size it declares.
    """
    if len(data) < _HEADER.size:
        raise ValueError(f"NatNet packet of {len(data)} bytes is shorter than its 4-byte header")
    message_id, size = _HEADER.unpack_from(data)
    if len(data) - _HEADER.size < size:
        raise ValueError(f"NatNet packet declares {size} payload bytes but has {len(data) - _HEADER.size}")
    return message_id, bytes(data[_HEADER.size : _HEADER.size + size])


@dataclass(frozen=True)
class WireBody:
    """One rigid body as the server streams it.

    Attributes
    ----------
    body_id : int
        Motive's streaming id.
    name : str
    pos_m : tuple of 3 float
        Position in the streamed world frame [m].
    quat_xyzw : tuple of 4 float
    tracking_valid : bool
    mean_error_m : float
        Mean marker error [m].
    markers_m : tuple of positions
        World positions of the body's markers this frame (empty when not streamed or occluded).
    """

    body_id: int
    name: str
    pos_m: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    tracking_valid: bool = True
    mean_error_m: float = 0.0
    markers_m: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class BodyModel:
    """A rigid body's model definition: id, name and marker constellation (body frame) [m]."""

    body_id: int
    name: str
    marker_offsets_m: tuple[tuple[float, float, float], ...] = ()


def encode_server_info(
    *,
    natnet_version: tuple[int, int],
    app_name: str = "Motive",
    app_version: tuple[int, int, int, int] | None = None,
    clock_hz: int = 10_000_000,
    data_port: int = 1511,
    multicast: bool = False,
    multicast_address: str = "239.255.42.99",
) -> bytes:
    """The ``NAT_SERVERINFO`` packet Motive sends in reply to ``NAT_CONNECT``."""
    version = check_version(natnet_version)
    app = app_version or MOTIVE_VERSION_FOR[version]
    name = app_name.encode("utf-8")[: MAX_NAME_BYTES - 1].ljust(MAX_NAME_BYTES, b"\0")
    group = [int(octet) for octet in multicast_address.split(".")]
    payload = (
        name
        + bytes(app)
        + bytes((*version, 0, 0))
        + _SERVER_INFO_TAIL.pack(clock_hz, data_port, multicast, *group)
    )
    return packet(NAT_SERVERINFO, payload)


def _dataset(version: tuple[int, int], dataset_type: int, body: bytes) -> bytes:
    head = _I32.pack(dataset_type)
    if _has_sizes(version):
        head += _I32.pack(len(body))
    return head + body


def encode_model_def(models: list[BodyModel], *, natnet_version: tuple[int, int], marker_sets: bool = True) -> bytes:
    """The ``NAT_MODELDEF`` packet describing ``models`` (marker sets first, as Motive lists them)."""
    version = check_version(natnet_version)
    datasets: list[bytes] = []
    if marker_sets:
        for model in models:
            body = _cstr(model.name) + _I32.pack(len(model.marker_offsets_m))
            body += b"".join(_cstr(f"Marker{i + 1}") for i in range(len(model.marker_offsets_m)))
            datasets.append(_dataset(version, DATASET_MARKER_SET, body))
    for model in models:
        n = len(model.marker_offsets_m)
        body = _cstr(model.name) + struct.pack("<ii3f", model.body_id, -1, 0.0, 0.0, 0.0)
        body += _I32.pack(n)
        body += b"".join(_VEC3.pack(*offset) for offset in model.marker_offsets_m)
        body += b"".join(_I32.pack(0) for _ in range(n))  # required active labels: passive markers
        if version >= (4, 0):
            body += b"".join(_cstr(f"Marker{i + 1}") for i in range(n))
        datasets.append(_dataset(version, DATASET_RIGID_BODY, body))
    return packet(NAT_MODELDEF, _I32.pack(len(datasets)) + b"".join(datasets))


def _section(version: tuple[int, int], count: int, body: bytes) -> bytes:
    head = _I32.pack(count)
    if _has_sizes(version):
        head += _I32.pack(len(body))
    return head + body


@dataclass(frozen=True)
class FrameStamps:
    """Timing fields of a frame's suffix.

    Attributes
    ----------
    timestamp_s : float
        Motive's frame timestamp: seconds since it started streaming.
    camera_mid_exposure_ticks, data_received_ticks, transmit_ticks : int
        High-resolution clock ticks (at the server info's clock frequency).
    precision_s, precision_frac : int
        PTP-style wall time: whole seconds and the fraction in units of 2**-32 s (NatNet 4.x).
    """

    timestamp_s: float
    camera_mid_exposure_ticks: int = 0
    data_received_ticks: int = 0
    transmit_ticks: int = 0
    precision_s: int = 0
    precision_frac: int = 0


def encode_frame(
    frame_number: int,
    bodies: list[WireBody],
    stamps: FrameStamps,
    *,
    natnet_version: tuple[int, int],
    marker_sets: bool = True,
    models_changed: bool = False,
) -> bytes:
    """The ``NAT_FRAMEOFDATA`` packet for one frame.

    Parameters
    ----------
    frame_number : int
    bodies : list of WireBody
    stamps : FrameStamps
    natnet_version : (int, int)
    marker_sets : bool
        Stream each body's markers as a marker set and as labeled markers, as Motive does
        when marker streaming is on.
    models_changed : bool
        Set the "tracked models changed" flag (bodies were added or removed).
    """
    version = check_version(natnet_version)
    out = bytearray(_I32.pack(frame_number))
    if marker_sets:
        sets = bytearray()
        for body in bodies:
            sets += _cstr(body.name) + _I32.pack(len(body.markers_m))
            for marker in body.markers_m:
                sets += _VEC3.pack(*marker)
        out += _section(version, len(bodies), bytes(sets))
    else:
        out += _section(version, 0, b"")
    out += _section(version, 0, b"")  # legacy "other" markers: deprecated, Motive sends none
    rigid = bytearray()
    for body in bodies:
        rigid += _RIGID_BODY.pack(
            body.body_id, *body.pos_m, *body.quat_xyzw, body.mean_error_m,
            RIGID_BODY_TRACKING_VALID if body.tracking_valid else 0,
        )
    out += _section(version, len(bodies), bytes(rigid))
    out += _section(version, 0, b"")  # skeletons
    if version >= (4, 1):
        out += _section(version, 0, b"")  # assets
    labeled = bytearray()
    count = 0
    if marker_sets:
        for body in bodies:
            for index, marker in enumerate(body.markers_m):
                labeled += _LABELED_MARKER.pack(
                    (body.body_id << 16) | (index + 1), *marker, MARKER_SIZE_M, LABELED_MARKER_PARAMS, 0.0002
                )
                count += 1
    out += _section(version, count, bytes(labeled))
    out += _section(version, 0, b"")  # force plates
    out += _section(version, 0, b"")  # devices
    out += _SUFFIX_3.pack(
        0, 0, stamps.timestamp_s, stamps.camera_mid_exposure_ticks, stamps.data_received_ticks, stamps.transmit_ticks
    )
    if version >= (4, 0):
        out += _PRECISION_STAMP.pack(stamps.precision_s, stamps.precision_frac)
    out += _SUFFIX_END.pack(FRAME_TRACKED_MODELS_CHANGED if models_changed else 0, 0)
    return packet(NAT_FRAMEOFDATA, bytes(out))


def encode_response(code: int) -> bytes:
    """A ``NAT_RESPONSE`` carrying an integer result (0 = success), as Motive answers commands."""
    return packet(NAT_RESPONSE, _I32.pack(code))


def encode_response_text(text: str) -> bytes:
    """A ``NAT_RESPONSE`` carrying a string (for example ``Bitstream,4.1``)."""
    return packet(NAT_RESPONSE, _cstr(text))


def encode_unrecognized() -> bytes:
    """``NAT_UNRECOGNIZED_REQUEST``: the reply to a message id Motive does not know."""
    return packet(NAT_UNRECOGNIZED_REQUEST, b"")


def encode_echo_response(request_payload: bytes, server_ticks: int) -> bytes:
    """``NAT_ECHORESPONSE``: the client's 8-byte stamp echoed, then the server's tick count."""
    client_stamp = (request_payload + bytes(8))[:8]
    return packet(NAT_ECHORESPONSE, client_stamp + struct.pack("<Q", server_ticks))
