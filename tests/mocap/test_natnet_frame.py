"""The fast NatNet frame parse gives the very DataFrame natnet's own parser gives, for every
protocol version the fake Motive server speaks, with and without markers streamed."""

from __future__ import annotations

import struct

import natnet
import pytest
from natnet.packet_buffer import PacketBuffer

from swarmtouch.mocap.natnet_frame import body_rows, read_bodies, read_frame
from swarmtouch.mocap.trajectory import FigureEightTrajectory
from swarmtouch_sim.mocap import FakeMotiveConfig, FakeMotiveServer, MocapScene
from swarmtouch_sim.mocap import natnet_wire as wire


def _payloads(version, markers: bool, bodies: int, frames: int = 5) -> list[bytes]:
    extra = {f"cf{i}": ((0.3 * i, -0.2 * i, 1.0 + 0.01 * i), (0.0, 0.0, 0.3826834, 0.9238795)) for i in range(bodies)}
    scene = MocapScene(FigureEightTrajectory(), extra_bodies=lambda: extra)
    server = FakeMotiveServer(scene, FakeMotiveConfig(natnet_version=version, realtime=False, stream_markers=markers))
    return [wire.split_packet(server._build_frame(i, i / 120.0))[1] for i in range(frames)]


@pytest.mark.parametrize("version", sorted(wire.SUPPORTED_VERSIONS))
@pytest.mark.parametrize("markers", [True, False])
def test_same_frame_as_natnet(version, markers):
    nat_version = natnet.Version(*version)
    for payload in _payloads(version, markers, bodies=12):
        ours = read_frame(payload, nat_version)
        theirs = natnet.DataFrame.read_from_buffer(PacketBuffer(payload), nat_version)
        assert ours == theirs
        assert len(ours.rigid_bodies) == 13  # the hand and 12 drones
        assert all(rb.tracking_valid for rb in ours.rigid_bodies)


def test_tracking_lost_bit_and_values_read_per_body():
    version = (4, 1)
    payload = bytearray(_payloads(version, False, bodies=3, frames=1)[0])
    # The rigid-body section follows the (empty) marker sets and legacy markers: count + size each.
    at = 4 + 8 + 8
    (count,) = struct.unpack_from("<I", payload, at)
    first = at + 8
    struct.pack_into("<I3f4ffH", payload, first + 38, 77, 1.5, -2.5, 0.25, 0.0, 0.0, 0.0, 1.0, 0.001, 0)
    ours = read_frame(bytes(payload), natnet.Version(*version))
    assert ours == natnet.DataFrame.read_from_buffer(PacketBuffer(bytes(payload)), natnet.Version(*version))
    body = ours.rigid_bodies[1]
    assert count == 4 and body.id_num == 77 and body.pos == (1.5, -2.5, 0.25) and body.tracking_valid is False
    assert read_bodies(bytes(payload), natnet.Version(*version)).rows[1] == (77, 1.5, -2.5, 0.25, 0.0, 0.0, 0.0, 1.0, False)


def _parse(parse):
    try:
        return parse()
    except Exception as exc:  # noqa: BLE001 - compared by type
        return type(exc)


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_truncated_frame_fails_like_natnet(version):
    payload = _payloads(version, True, bodies=4, frames=1)[0]
    nat_version = natnet.Version(*version)
    raised = 0
    for cut in range(4, len(payload), 7):
        theirs = _parse(lambda: natnet.DataFrame.read_from_buffer(PacketBuffer(payload[:cut]), nat_version))
        ours = _parse(lambda: read_frame(payload[:cut], nat_version))
        assert ours == theirs, cut
        raised += theirs is struct.error
    assert raised > 10


@pytest.mark.parametrize("version", sorted(wire.SUPPORTED_VERSIONS))
@pytest.mark.parametrize("markers", [True, False])
def test_bodies_alone_are_natnets_bodies(version, markers):
    """The runtime's read (rigid bodies as rows, markers skipped) gives natnet's bodies, field by field."""
    nat_version = natnet.Version(*version)
    for payload in _payloads(version, markers, bodies=12):
        theirs = natnet.DataFrame.read_from_buffer(PacketBuffer(payload), nat_version)
        rows = read_bodies(payload, nat_version)
        assert rows == body_rows(theirs)
        assert rows.frame_number == theirs.prefix.frame_number and rows.timestamp_s == theirs.suffix.timestamp
        assert [r[:8] for r in rows.rows] == [(rb.id_num, *rb.pos, *rb.rot) for rb in theirs.rigid_bodies]
        assert len(rows.rows) == 13 and all(r[8] is True for r in rows.rows)


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_truncated_frame_fails_for_the_bodies_alone_too(version):
    payload = _payloads(version, True, bodies=4, frames=1)[0]
    nat_version = natnet.Version(*version)
    for cut in range(4, len(payload), 7):
        theirs = _parse(lambda: natnet.DataFrame.read_from_buffer(PacketBuffer(payload[:cut]), nat_version))
        ours = _parse(lambda: read_bodies(payload[:cut], nat_version))
        assert ours == (body_rows(theirs) if isinstance(theirs, natnet.DataFrame) else theirs), cut
