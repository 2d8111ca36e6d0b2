"""The fake Motive server at the packet level: what Motive sends, checked byte by byte.

Clients other than ``natnet`` (NatNet's C library, libmotioncapture) read fields that the
``natnet`` package ignores, so these are checked here with raw sockets and ``struct``.
"""

from __future__ import annotations

import socket
import struct

import natnet
import pytest
from natnet.packet_buffer import PacketBuffer

from swarmtouch.mocap.trajectory import HoldTrajectory
from swarmtouch_sim.mocap import SUPPORTED_VERSIONS, MocapScene
from swarmtouch_sim.mocap import natnet_wire as wire

VERSIONS = [pytest.param(v, id=f"natnet{v[0]}.{v[1]}") for v in SUPPORTED_VERSIONS]


@pytest.fixture
def client_socket():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    yield sock
    sock.close()


def request(sock, server, message_id: int, payload: bytes = b"") -> tuple[int, bytes]:
    sock.sendto(wire.packet(message_id, payload), ("127.0.0.1", server.command_port))
    data, _ = sock.recvfrom(65536)
    return wire.split_packet(data)


@pytest.mark.parametrize("multicast", [False, True], ids=["unicast", "multicast"])
def test_server_info_is_motives_279_byte_sender_server(multicast, make_server, client_socket):
    server = make_server(MocapScene(HoldTrajectory()), natnet_version=(4, 1), multicast=multicast, realtime=False)
    message_id, payload = request(client_socket, server, wire.NAT_CONNECT, b"Ping\0")
    assert message_id == wire.NAT_SERVERINFO and len(payload) == 279
    assert payload[:256].rstrip(b"\0") == b"Motive"
    assert tuple(payload[256:260]) == (3, 1, 0, 0) and tuple(payload[260:264]) == (4, 1, 0, 0)
    clock_hz, data_port, is_multicast, *group = struct.unpack_from("<QH?4B", payload, 264)
    assert clock_hz == 10_000_000 and data_port == server.data_port and is_multicast is multicast
    assert group == [239, 255, 42, 99]


def test_unicast_frames_leave_the_data_port_towards_the_connected_socket(make_server, client_socket):
    server = make_server(MocapScene(HoldTrajectory()), realtime=False)
    request(client_socket, server, wire.NAT_CONNECT)
    assert server.wait_for_clients(1, 2.0)
    server.step()
    data, (host, port) = client_socket.recvfrom(65536)
    assert wire.split_packet(data)[0] == wire.NAT_FRAMEOFDATA
    assert (host, port) == ("127.0.0.1", server.data_port)


def test_keepalive_gets_no_reply_and_unknown_messages_are_unrecognized(make_server, client_socket):
    server = make_server(MocapScene(HoldTrajectory()), realtime=False)
    client_socket.sendto(wire.packet(wire.NAT_KEEPALIVE, b""), ("127.0.0.1", server.command_port))
    assert request(client_socket, server, 77) == (wire.NAT_UNRECOGNIZED_REQUEST, b"")
    assert server.stats().requests == {"keepalive": 1, "unrecognized": 1}


def test_echo_request_returns_client_stamp_and_server_ticks(make_server, client_socket):
    server = make_server(MocapScene(HoldTrajectory()), realtime=False)
    message_id, payload = request(client_socket, server, wire.NAT_ECHOREQUEST, struct.pack("<Q", 123456789))
    client_stamp, server_ticks = struct.unpack("<QQ", payload)
    assert message_id == wire.NAT_ECHORESPONSE and client_stamp == 123456789 and server_ticks > 0


def test_bitstream_command_switches_unicast_stream_version(make_server, client_socket):
    server = make_server(MocapScene(HoldTrajectory()), natnet_version=(4, 1), realtime=False)
    assert request(client_socket, server, wire.NAT_REQUEST, b"Bitstream\0") == (wire.NAT_RESPONSE, b"Bitstream,4.1\0")
    assert request(client_socket, server, wire.NAT_REQUEST, b"Bitstream,3.1\0") == (wire.NAT_RESPONSE, struct.pack("<i", 0))
    assert server.natnet_version == (3, 1)
    assert request(client_socket, server, wire.NAT_REQUEST, b"Bitstream,9.9\0") == (wire.NAT_RESPONSE, struct.pack("<i", -1))
    assert server.natnet_version == (3, 1)


@pytest.mark.parametrize("version", VERSIONS)
def test_frame_decodes_completely_with_natnet_and_ends_with_end_of_data_tag(version):
    bodies = [
        wire.WireBody(1, "hand", (0.1, 0.2, 0.3), (0.0, 0.0, 0.0, 1.0), True, 0.0005, ((0.1, 0.2, 0.33), (0.12, 0.2, 0.3))),
        wire.WireBody(2, "cf1", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), False),
    ]
    stamps = wire.FrameStamps(1.5, 10, 20, 30, 1_700_000_000, 2**31)
    message_id, payload = wire.split_packet(wire.encode_frame(42, bodies, stamps, natnet_version=version))
    buffer = PacketBuffer(payload)
    frame = natnet.DataFrame.read_from_buffer(buffer, natnet.Version(*version))
    assert frame.prefix.frame_number == 42
    assert [ms.model_name for ms in frame.marker_sets] == ["hand", "cf1"]
    assert [rb.tracking_valid for rb in frame.rigid_bodies] == [True, False]
    assert [lm.model_id for lm in frame.labeled_markers] == [1, 1]
    assert frame.suffix.timestamp == 1.5
    assert frame.suffix.stamp_transmit == 30
    # natnet stops before the 4.x precision timestamp; everything after it is ours to check.
    tail = payload[buffer.pointer - 2 :]
    if version >= (4, 0):
        assert struct.unpack("<IIhi", tail[: 14]) == (1_700_000_000, 2**31, 0, 0)
        assert len(tail) == 14
    else:
        assert struct.unpack("<hi", tail) == (0, 0)


@pytest.mark.parametrize("version", VERSIONS)
def test_model_definitions_decode_with_natnet(version):
    models = [wire.BodyModel(1, "hand", ((0.01, 0.0, 0.0), (0.0, 0.02, 0.0), (0.0, 0.0, 0.03))), wire.BodyModel(5, "cf1")]
    _, payload = wire.split_packet(wire.encode_model_def(models, natnet_version=version))
    buffer = PacketBuffer(payload)
    descriptions = natnet.DataDescriptions.read_from_buffer(buffer, natnet.Version(*version))
    assert buffer.pointer == len(payload)
    assert [(rb.id_num, rb.name) for rb in descriptions.rigid_bodies] == [(1, "hand"), (5, "cf1")]
    assert [ms.name for ms in descriptions.marker_sets] == ["hand", "cf1"]
    assert len(descriptions.rigid_bodies[0].markers) == 3


def test_unsupported_version_and_truncated_packets_are_refused_clearly():
    with pytest.raises(ValueError, match=r"NatNet 2\.9 is not supported.*3\.0, 3\.1, 4\.0, 4\.1"):
        wire.check_version((2, 9))
    with pytest.raises(ValueError, match="declares 10 payload bytes but has 2"):
        wire.split_packet(struct.pack("<HH", 7, 10) + b"ab")
