"""Motion capture in: frames of named rigid bodies from OptiTrack, Vicon, Qualisys... or a file.

One interface (:class:`MocapSource` delivering :class:`MocapFrame`), sources picked by name from
config (:func:`parse_source_config`, :func:`create_source`):

- ``natnet``: OptiTrack Motive through the ``natnet`` package, unicast or multicast, NatNet 3.x/4.x;
- ``motioncapture``: IMRCLab's libmotioncapture (Vicon, Qualisys, OptiTrack, VRPN, mock), an
  optional extra: ``pip install 'swarmtouch[motioncapture]'``;
- ``replay``: a recorded trajectory file, at recorded or scaled speed, in real time or stepped;
- ``synthetic``: a hand profile (sweep, figure eight, hold) played in-process, no network.

Trajectories (:mod:`swarmtouch.mocap.trajectory`) are the same motions as pure functions of time.
"""

from swarmtouch.mocap.config import MocapConfigError, MocapError
from swarmtouch.mocap.frame import IDENTITY_QUAT, BodyPose, MocapFrame, Received
from swarmtouch.mocap.source import (
    SOURCE_TYPES,
    MocapConnectError,
    MocapSource,
    MocapUnavailableError,
    SourceConfig,
    SourceStats,
    create_source,
    open_source,
    parse_source_config,
)

__all__ = [
    "IDENTITY_QUAT",
    "SOURCE_TYPES",
    "BodyPose",
    "MocapConfigError",
    "MocapConnectError",
    "MocapError",
    "MocapFrame",
    "MocapSource",
    "MocapUnavailableError",
    "Received",
    "SourceConfig",
    "SourceStats",
    "create_source",
    "open_source",
    "parse_source_config",
]
