"""A faster parse of NatNet's frame of data (``NAT_FRAMEOFDATA``) into ``natnet.DataFrame``.

``natnet`` 0.3 reads every value with its own ``struct.Struct`` and compares protocol versions
per body and per marker: a 50-body frame with Motive's markers took 1.2-1.9 ms to parse
(bench/bench_mocap.py), about 17 % of the runtime's GIL time at 50 drones (py-spy). Here the
fixed-size records (rigid bodies, labeled markers, marker positions) are read with one
``struct.iter_unpack`` over their block and the version checks are done once per frame; the
rest (prefix, skeletons, assets, force plates, devices, suffix) is natnet's own code on the
same buffer. The result is the same ``natnet.DataFrame`` natnet builds (equal, field by field:
tests/mocap/test_natnet_frame.py), so everything downstream is unchanged.
"""

from __future__ import annotations

import struct
from dataclasses import fields
from typing import NamedTuple

import natnet
from natnet.data_frame import DataFrame, LabeledMarker, MarkerSet, RigidBody
from natnet.data_types import Vec3
from natnet.packet_buffer import PacketBuffer

#: The oldest protocol this parser reads (rigid bodies without their markers: NatNet 3.0, Motive
#: 2.0, 2017); older frames go to natnet's own parser.
MIN_VERSION = natnet.Version(3, 0)
_RIGID_BODY = struct.Struct("<I3f4ffH")  # id, pos, rot, marker error, params (bit 0: tracking valid)
_LABELED_MARKER = struct.Struct("<I3ffHf")  # id, pos, size, params, residual
_VEC3 = struct.Struct("<3f")
_UINT32 = struct.Struct("<I")
_FIELDS = [(f.name, f.type) for f in fields(DataFrame)]


def _records(buffer: PacketBuffer, record: struct.Struct, count: int, keep: bool = True) -> list[tuple]:
    start = buffer.pointer
    end = start + record.size * count
    if end > len(buffer.data):
        raise struct.error(f"NatNet frame truncated: {count} records of {record.size} bytes do not fit")
    buffer.pointer = end
    return list(record.iter_unpack(buffer.data[start:end])) if keep else []


def _rigid_bodies(buffer: PacketBuffer, count: int) -> tuple[RigidBody, ...]:
    return tuple(RigidBody(r[0], r[1:4], r[4:8], None, (r[9] & 0x01) != 0, r[8])
                 for r in _records(buffer, _RIGID_BODY, count))


def _labeled_markers(buffer: PacketBuffer, count: int) -> tuple[LabeledMarker, ...]:
    return tuple(LabeledMarker(r[0], r[1:4], r[4], r[5], r[6]) for r in _records(buffer, _LABELED_MARKER, count))


def _marker_sets(buffer: PacketBuffer, count: int) -> tuple[MarkerSet, ...]:
    out = []
    for _ in range(count):
        name = buffer.read_string()
        (markers,) = _UINT32.unpack_from(buffer.data, buffer.pointer)
        buffer.pointer += 4
        out.append(MarkerSet(name, tuple(_records(buffer, _VEC3, markers))))
    return tuple(out)


def _skip_marker_sets(buffer: PacketBuffer, count: int) -> tuple:
    for _ in range(count):
        buffer.read_string()
        (markers,) = _UINT32.unpack_from(buffer.data, buffer.pointer)
        buffer.pointer += 4
        _records(buffer, _VEC3, markers, keep=False)
    return ()


_FAST = {"rigid_bodies": _rigid_bodies, "labeled_markers": _labeled_markers, "marker_sets": _marker_sets}
#: What the runtime reads of a frame: the rigid bodies as plain rows; the markers are skipped.
_BODIES = {"rigid_bodies": lambda buffer, count: _records(buffer, _RIGID_BODY, count),
           "labeled_markers": lambda buffer, count: _records(buffer, _LABELED_MARKER, count, keep=False),
           "marker_sets": _skip_marker_sets,
           "unlabeled_marker_pos": lambda buffer, count: _records(buffer, _VEC3, count, keep=False)}


class BodyRows(NamedTuple):
    """A frame's rigid bodies, as :func:`read_bodies` reads them (no object per body).

    Attributes
    ----------
    frame_number : int
    timestamp_s : float
        Motive's frame timestamp (the suffix's).
    rows : list of tuple
        Per rigid body ``(id, x, y, z, qx, qy, qz, qw, tracking_valid)`` as NatNet streamed them.
    """

    frame_number: int
    timestamp_s: float
    rows: list


def body_rows(frame: DataFrame) -> BodyRows:
    """The rigid bodies of a ``natnet.DataFrame`` as :func:`read_bodies` gives them."""
    return BodyRows(frame.prefix.frame_number, frame.suffix.timestamp,
                    [(rb.id_num, *rb.pos, *rb.rot, rb.tracking_valid is not False) for rb in frame.rigid_bodies])


def read_bodies(payload: bytes | memoryview, version: natnet.Version) -> BodyRows:
    """The rigid bodies of a ``NAT_FRAMEOFDATA`` payload, without building natnet's objects for them
    or for the markers (which are checked for length and skipped): what the runtime needs of a
    frame, equal to :func:`body_rows` of :func:`read_frame` (tests/mocap/test_natnet_frame.py).

    Raises
    ------
    struct.error
        The payload is shorter than its counts say.
    """
    if version < MIN_VERSION:
        return body_rows(read_frame(payload, version))
    kwargs = _read_sections(PacketBuffer(payload), version, _BODIES)
    return BodyRows(kwargs["prefix"].frame_number, kwargs["suffix"].timestamp,
                    [(*r[:8], (r[9] & 0x01) != 0) for r in kwargs["rigid_bodies"]])


def read_frame(payload: bytes | memoryview, version: natnet.Version) -> DataFrame:
    """Parse a ``NAT_FRAMEOFDATA`` payload (the packet without its 4-byte header).

    Raises
    ------
    struct.error
        The payload is shorter than its counts say (as natnet does).
    """
    buffer = PacketBuffer(payload)
    if version < MIN_VERSION:
        return DataFrame.read_from_buffer(buffer, version)
    return DataFrame(**_read_sections(buffer, version, _FAST))


def _read_sections(buffer: PacketBuffer, version: natnet.Version, fast: dict) -> dict:
    sized = version >= natnet.Version(4, 1)
    kwargs = {}
    for name, kind in _FIELDS:
        if version < DataFrame.MIN_VERSIONS[name]:
            kwargs[name] = None
        elif name in ("prefix", "suffix"):
            kwargs[name] = kind.read_from_buffer(buffer, version)
        else:
            (count,) = _UINT32.unpack_from(buffer.data, buffer.pointer)
            buffer.pointer += 8 if sized else 4  # 4.1 and later: the section's byte size follows
            read = fast.get(name)
            if read is not None:
                kwargs[name] = read(buffer, count)
            elif kind.__args__[0] == Vec3:
                kwargs[name] = tuple(_records(buffer, _VEC3, count))
            else:
                element = kind.__args__[0]
                kwargs[name] = tuple(element.read_from_buffer(buffer, version) for _ in range(count))
    return kwargs
