"""The ``rosbag`` source: poses recorded in a ROS bag, replayed on the bag's own clock.

``[mocap] type = "rosbag"`` with ``path`` (a ROS 1 ``.bag`` or a ROS 2 bag directory, MCAP or
sqlite3) and a topic per body::

    [mocap]
    type = "rosbag"
    path = "flight/recording.bag"
    topics = { hand = "/vicon/glove/glove", cf1 = "/vicon/cf1/cf1" }

It plays like the ``replay`` source (``speed``, ``loop``, ``rate_hz``, ``offset_m``,
``stepped``); the reading is :func:`swarmtouch.mocap.rosbag_reader.read_bag`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from swarmtouch.mocap.config import require
from swarmtouch.mocap.replay_source import PlaybackSettings, ReplaySource
from swarmtouch.mocap.rosbag_reader import is_bag, read_bag


@dataclass(frozen=True)
class RosbagConfig(PlaybackSettings):
    """Settings of the ``rosbag`` source.

    Attributes
    ----------
    path : str
        ROS 1 ``.bag`` file or ROS 2 bag directory (``metadata.yaml`` with MCAP or sqlite3).
    topics : Mapping[str, str]
        Body name -> topic (``TransformStamped``, ``PoseStamped``, or ``TFMessage`` as
        ``"/tf#child_frame"``).
    speed, loop, rate_hz, offset_m, stepped
        As for the ``replay`` source.
    """

    path: str
    topics: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        require(Path(self.path).exists() and is_bag(self.path),
                f"path: {self.path!r} is not a ROS bag; give a .bag file or a ROS 2 bag directory")
        require(bool(self.topics) and all(isinstance(t, str) and t.startswith("/") for t in self.topics.values()),
                f"topics: give a topic per body, e.g. {{ hand = \"/vicon/glove/glove\" }}, got {dict(self.topics)!r}")
        super().__post_init__()


class RosbagSource(ReplaySource):
    """Play the bodies of a ROS bag as if a mocap system were streaming them."""

    kind = "rosbag"
    config_class = RosbagConfig

    def describe(self) -> str:
        cfg = self.config
        timing = f"resampled at {cfg.rate_hz} Hz" if cfg.rate_hz else "on the bag's clock"
        return f"rosbag {cfg.path} ({', '.join(sorted(cfg.topics))}) x{cfg.speed} {timing}{' looped' if cfg.loop else ''}"

    def _load(self) -> None:
        self._use(read_bag(self.config.path, self.config.topics))
