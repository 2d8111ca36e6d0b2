"""Read body poses out of ROS bags (ROS 1 ``.bag``, ROS 2 MCAP or sqlite3) with ``rosbags``.

One topic per body. Understood message types: ``geometry_msgs/TransformStamped``,
``geometry_msgs/PoseStamped`` and ``tf2_msgs/TFMessage``. A TF topic carries many frames, so a
body is picked by child frame: ``"/tf#cf1"`` takes the transforms whose ``child_frame_id`` is
``cf1`` (``#`` cannot occur in a ROS name); a bare ``"/tf"`` takes the body's own name.

Times are the messages' header stamps (the instant the mocap frame was taken, as the shared
flights' CSVs use them), in seconds from the first selected message. Bodies are put on one
time base, the union of their stamps; a body holds its last pose until its next message
(Vicon publishes every body of a frame with the same stamp, so in practice nothing is held)
and is untracked before its first.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from swarmtouch.mocap.recording import BodyTrack, Recording, RecordingError

#: Message types we read a pose from (ROS 2 spelling; ROS 1 bags are normalised to it).
POSE_TYPES = ("geometry_msgs/msg/TransformStamped", "geometry_msgs/msg/PoseStamped", "tf2_msgs/msg/TFMessage")
#: Suffixes and markers that make a path a bag.
BAG_SUFFIXES = (".bag", ".mcap", ".db3")


def is_bag(path: str | Path) -> bool:
    """True for a ROS 1 bag file or a ROS 2 bag (its directory with ``metadata.yaml``, or a file in it)."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix in BAG_SUFFIXES


def _bag_paths(path: Path) -> Path:
    """The path ``AnyReader`` opens: a ROS 1 file, or the ROS 2 bag directory."""
    if path.suffix in (".mcap", ".db3") and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return path


def _stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _poses(msg, msgtype: str, child: str) -> list[tuple[float, tuple[float, ...], tuple[float, ...]]]:
    """(stamp, position, quaternion xyzw) of the pose(s) one message holds for a body."""
    if msgtype == "geometry_msgs/msg/TransformStamped":
        tr = msg.transform
        return [(_stamp_s(msg.header), (tr.translation.x, tr.translation.y, tr.translation.z),
                 (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w))]
    if msgtype == "geometry_msgs/msg/PoseStamped":
        p = msg.pose
        return [(_stamp_s(msg.header), (p.position.x, p.position.y, p.position.z),
                 (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w))]
    out = []
    for ts in msg.transforms:  # tf2_msgs/TFMessage
        if ts.child_frame_id.lstrip("/") == child:
            out.extend(_poses(ts, "geometry_msgs/msg/TransformStamped", child))
    return out


def read_bag(path: str | Path, topics: Mapping[str, str]) -> Recording:
    """Load the bodies ``topics`` names (body -> topic) from a bag, on one time base.

    Raises
    ------
    RecordingError
        As :func:`read_bag_samples`.
    """
    return _on_one_clock(read_bag_samples(path, topics), str(path))


def read_bag_samples(path: str | Path, topics: Mapping[str, str]) -> dict[str, list]:
    """Every pose of each body ``topics`` names (body -> topic): ``(stamp_s, xyz, xyzw)`` rows,
    stamps in seconds as recorded (absolute).

    Raises
    ------
    RecordingError
        The bag cannot be opened, a topic is missing or of a type we do not read, or a body
        has no message; the message names bag, topic and the fix.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise RecordingError(f"bag {path}: no such file or directory; give the .bag file or the ROS 2 bag directory")
    if not topics:
        raise RecordingError(f"bag {path}: name a topic per body, e.g. topics = {{ hand = \"/vicon/glove/glove\" }}")
    wanted: dict[str, list[tuple[str, str]]] = {}  # topic -> [(body, child frame)]
    for body, spec in topics.items():
        topic, _, child = spec.partition("#")
        wanted.setdefault(topic, []).append((body, child or body))
    samples: dict[str, list] = {body: [] for body in topics}
    try:
        reader = AnyReader([_bag_paths(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own error classes per format
        raise RecordingError(f"bag {path}: cannot open it as a ROS 1 or ROS 2 bag ({exc})") from None
    try:
        found = {c.topic: c.msgtype for c in reader.connections}
        for topic in wanted:
            if topic not in found:
                raise RecordingError(f"bag {path}: no topic {topic!r}; it has {', '.join(sorted(found))}")
            if found[topic] not in POSE_TYPES:
                raise RecordingError(f"bag {path}: topic {topic!r} is {found[topic]}; "
                                     f"choose a topic of type {', '.join(POSE_TYPES)}")
        connections = [c for c in reader.connections if c.topic in wanted]
        for conn, _t_ns, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, conn.msgtype)
            for body, child in wanted[conn.topic]:
                samples[body].extend(_poses(msg, conn.msgtype, child))
    finally:
        reader.close()
    for body, rows in samples.items():
        if not rows:
            raise RecordingError(f"bag {path}: no pose of body {body!r} on {topics[body]!r}; "
                                 "for a TF topic give the child frame as topic#frame")
    return samples


def _on_one_clock(samples: Mapping[str, list], source: str) -> Recording:
    """Put every body's (stamp, pos, quat) samples on the union of their stamps."""
    per_body = {}
    for body, rows in samples.items():
        rows = sorted(rows, key=lambda r: r[0])
        t = np.array([r[0] for r in rows])
        keep = np.concatenate([[True], np.diff(t) > 0])  # a repeated stamp is the same frame
        per_body[body] = (t[keep], np.array([r[1] for r in rows])[keep], np.array([r[2] for r in rows])[keep])
    times = np.unique(np.concatenate([t for t, _, _ in per_body.values()]))
    bodies = {}
    for body, (t, pos, quat) in per_body.items():
        idx = np.searchsorted(t, times, side="right") - 1
        valid = idx >= 0
        idx = np.maximum(idx, 0)
        norms = np.linalg.norm(quat, axis=1)
        valid &= norms[idx] > 1e-6
        q = quat[idx] / np.where(norms[idx] > 1e-6, norms[idx], 1.0)[:, None]
        bodies[body] = BodyTrack(pos_m=np.where(valid[:, None], pos[idx], 0.0),
                                 quat_xyzw=np.where(valid[:, None], q, [0.0, 0.0, 0.0, 1.0]), valid=valid)
    if len(times) < 2:
        raise RecordingError(f"bag {source}: needs at least two samples to replay, found {len(times)}")
    return Recording(times_s=times - times[0], bodies=bodies, source=source)


def bag_topics(path: str | Path) -> dict[str, str]:
    """Topic -> message type of every connection in a bag."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    try:
        with AnyReader([_bag_paths(Path(path))], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except Exception as exc:  # rosbags raises its own error classes per format
        raise RecordingError(f"bag {path}: cannot open it as a ROS 1 or ROS 2 bag ({exc})") from None
