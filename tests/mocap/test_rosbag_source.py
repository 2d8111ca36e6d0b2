"""The ``rosbag`` mocap source: the shared ROS 1 bag, and bags written by rosbags' own writers
(ROS 1; ROS 2 MCAP and sqlite3) with every message type it understands."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from swarmtouch.mocap.recording import RecordingError
from swarmtouch.mocap.rosbag_reader import read_bag
from swarmtouch.mocap.source import create_source, parse_source_config

from tests.crazyflie.flights_data import BAG_FLIGHT, flights_dir

STAMPS_S = (100.0, 100.01, 100.02, 100.035)


def _msgs(kind: str, ts):
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    Transform = ts.types["geometry_msgs/msg/Transform"]
    TS = ts.types["geometry_msgs/msg/TransformStamped"]
    out = []
    for k, t in enumerate(STAMPS_S):
        sec, nsec = int(t), int(round((t - int(t)) * 1e9))
        hdr = (Header(seq=k, stamp=Time(sec=sec, nanosec=nsec), frame_id="world")
               if "seq" in Header.__dataclass_fields__ else Header(stamp=Time(sec=sec, nanosec=nsec), frame_id="world"))
        xyz, q = (1.0 + k, 2.0 - k, 0.5 * k), (0.0, 0.0, np.sin(0.1 * k), np.cos(0.1 * k))
        if kind == "pose":
            Pose, Point = ts.types["geometry_msgs/msg/Pose"], ts.types["geometry_msgs/msg/Point"]
            msg = ts.types["geometry_msgs/msg/PoseStamped"](
                header=hdr, pose=Pose(position=Point(x=xyz[0], y=xyz[1], z=xyz[2]),
                                      orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])))
        else:
            tr = TS(header=hdr, child_frame_id="cf1",
                    transform=Transform(translation=Vector3(x=xyz[0], y=xyz[1], z=xyz[2]),
                                        rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])))
            if kind == "tf":
                other = TS(header=hdr, child_frame_id="hand",
                           transform=Transform(translation=Vector3(x=9.0, y=9.0, z=9.0),
                                               rotation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))
                msg = ts.types["tf2_msgs/msg/TFMessage"](transforms=[other, tr])
            else:
                msg = tr
        out.append((int(round(t * 1e9)) + 5_000_000, msg, xyz, q))
    return out


MSGTYPE = {"transform": "geometry_msgs/msg/TransformStamped", "pose": "geometry_msgs/msg/PoseStamped",
           "tf": "tf2_msgs/msg/TFMessage"}
TOPIC = {"transform": "/vicon/cf1/cf1", "pose": "/cf1/pose", "tf": "/tf"}


def write_bag(tmp_path: Path, fmt: str, kind: str) -> Path:
    if fmt == "ros1":
        ts = get_typestore(Stores.ROS1_NOETIC)
        # ROS 1's store lacks tf2_msgs; its definition is one line.
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
        path = tmp_path / "flight.bag"
        with Writer1(path) as writer:
            conn = writer.add_connection(TOPIC[kind], MSGTYPE[kind], typestore=ts)
            for t_ns, msg, _, _ in _msgs(kind, ts):
                writer.write(conn, t_ns, ts.serialize_ros1(msg, MSGTYPE[kind]))
        return path
    ts = get_typestore(Stores.ROS2_HUMBLE)
    path = tmp_path / f"flight_{fmt}"
    plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
    with Writer2(path, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection(TOPIC[kind], MSGTYPE[kind], typestore=ts)
        for t_ns, msg, _, _ in _msgs(kind, ts):
            writer.write(conn, t_ns, ts.serialize_cdr(msg, MSGTYPE[kind]))
    return path


@pytest.mark.parametrize("kind", ["transform", "pose", "tf"])
@pytest.mark.parametrize("fmt", ["ros1", "mcap", "sqlite3"])
def test_every_message_type_reads_from_every_bag_format(tmp_path, fmt, kind):
    path = write_bag(tmp_path, fmt, kind)
    topic = TOPIC[kind] + ("#cf1" if kind == "tf" else "")
    rec = read_bag(path, {"cf1": topic})
    expected = _msgs(kind, get_typestore(Stores.ROS2_HUMBLE))
    np.testing.assert_allclose(rec.times_s, np.array(STAMPS_S) - STAMPS_S[0], atol=1e-9)  # header stamps
    track = rec.bodies["cf1"]
    np.testing.assert_allclose(track.pos_m, [e[2] for e in expected], atol=1e-12)
    np.testing.assert_allclose(track.quat_xyzw, [e[3] for e in expected], atol=1e-12)
    assert track.valid.all()


def test_rosbag_source_replays_on_the_bag_clock_stepped_and_looped(tmp_path):
    path = write_bag(tmp_path, "mcap", "tf")
    config = parse_source_config({"type": "rosbag", "path": str(path), "topics": {"cf1": "/tf#cf1", "hand": "/tf"},
                                  "stepped": True, "loop": True, "speed": 2.0})
    with create_source(config) as source:
        assert source.advance_to(0.0) == 1
        assert source.advance_to(0.0174) == 2  # bag 10 and 20 ms at speed 2: 5 and 10 ms; 35 ms later
        frame = source.latest().frame
        assert frame.bodies["cf1"].pos_m == pytest.approx((3.0, 0.0, 1.0))
        assert frame.bodies["hand"].pos_m == pytest.approx((9.0, 9.0, 9.0))
        assert source.advance_to(1.0) > 4  # looped: frames keep coming


def test_shared_bag_hand_equals_the_hand_csv():
    folder = flights_dir() / BAG_FLIGHT
    rec = read_bag(folder / "recording.bag", {"hand": "/vicon/glove/glove", "cf1": "/vicon/cf1/cf1"})
    csv = np.loadtxt(folder / "hand_vicon.csv", delimiter=",", skiprows=1)
    hand = rec.bodies["hand"]
    assert len(rec.times_s) == len(csv)
    np.testing.assert_allclose(hand.pos_m, csv[:, 1:4], rtol=0, atol=1e-9)
    np.testing.assert_allclose(hand.quat_xyzw, csv[:, 4:8], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.times_s, csv[:, 0], rtol=0, atol=1e-6)  # the CSV keeps microseconds


def test_bad_bag_settings_say_what_to_fix(tmp_path):
    path = write_bag(tmp_path, "ros1", "pose")
    with pytest.raises(RecordingError, match="no topic '/nope'; it has /cf1/pose"):
        read_bag(path, {"cf1": "/nope"})
    with pytest.raises(Exception, match="mocap.path"):
        parse_source_config({"type": "rosbag", "path": str(tmp_path / "x.txt"), "topics": {"a": "/a"}})
    with pytest.raises(Exception, match="mocap.topics"):
        parse_source_config({"type": "rosbag", "path": str(path), "topics": {}})


def test_rosbag_source_streams_the_shared_bag_hand_as_recorded():
    folder = flights_dir() / BAG_FLIGHT
    config = parse_source_config({"type": "rosbag", "path": str(folder / "recording.bag"), "stepped": True,
                                  "topics": {"hand": "/vicon/glove/glove", "cf1": "/vicon/cf1/cf1"}})
    frames = []
    with create_source(config) as source:
        source.add_listener(lambda frame, _arrival: frames.append(frame))
        source.advance_to(1e6)
        assert source.finished
    csv = np.loadtxt(folder / "hand_vicon.csv", delimiter=",", skiprows=1)
    assert len(frames) == len(csv)
    np.testing.assert_allclose([f.bodies["hand"].pos_m for f in frames], csv[:, 1:4], rtol=0, atol=1e-9)
    np.testing.assert_allclose([f.timestamp_s for f in frames], csv[:, 0], rtol=0, atol=1e-6)
    assert all(f.bodies["cf1"].tracking_valid for f in frames)
