"""Recorded motion: timed poses of named bodies, and the readers that load them from files.

A reader turns one file format into a :class:`Recording`. Formats are registered by name in
:data:`RECORDING_FORMATS`; adding one (a SwarmTouch run log, say) is writing one reader function
and one entry, and both the ``replay`` source and the fake Motive server can then play it.
"""

from __future__ import annotations

import contextlib
import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from swarmtouch.mocap.config import MocapError

HAND_CSV_HEADER = ("t_s", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")


class RecordingError(MocapError, ValueError):
    """A recording file is missing, unreadable or malformed; the message names file and line."""


@dataclass(frozen=True)
class BodyTrack:
    """One body's samples in a recording.

    Attributes
    ----------
    pos_m : ndarray, shape (N, 3)
        Positions [m; world, z up].
    quat_xyzw : ndarray, shape (N, 4)
        Unit orientations, scalar last.
    valid : ndarray of bool, shape (N,)
        False where the body was not tracked (its pose there is meaningless).
    """

    pos_m: np.ndarray
    quat_xyzw: np.ndarray
    valid: np.ndarray


@dataclass(frozen=True)
class Recording:
    """Timed poses of one or more bodies.

    Attributes
    ----------
    times_s : ndarray, shape (N,)
        Sample times [s] from the recording's start, strictly increasing.
    bodies : Mapping[str, BodyTrack]
        Every body's track, sampled at ``times_s``.
    source : str
        Where it came from (a path), for logs.
    """

    times_s: np.ndarray
    bodies: Mapping[str, BodyTrack]
    source: str = ""

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.times_s[-1] - self.times_s[0])

    @property
    def sample_rate_hz(self) -> float:
        """Mean sample rate [Hz]."""
        return (len(self.times_s) - 1) / self.duration_s if self.duration_s > 0 else 0.0


@contextlib.contextmanager
def _text_errors(path: Path):
    """Turn a binary or non-UTF-8 file's decoding errors into a RecordingError naming it."""
    try:
        yield
    except (UnicodeDecodeError, csv.Error) as exc:
        raise RecordingError(f"{path}: not a UTF-8 text CSV ({exc}); give a recording file, not a binary one") from None


def read_hand_csv(path: Path, body: str = "hand") -> Recording:
    """Read a recorded hand trajectory (``t_s,x_m,y_m,z_m,qx,qy,qz,qw``, as shipped in the sim data).

    Empty or non-finite cells mark a sample where the body was not tracked.

    Parameters
    ----------
    path : Path
    body : str
        Name to give the single body of the file.

    Raises
    ------
    RecordingError
        Wrong header, a malformed line (named by number), times not increasing, or fewer than
        two samples.
    """
    try:
        handle = open(path, newline="", encoding="utf-8-sig")
    except OSError as exc:
        raise RecordingError(f"cannot read recording {path}: {exc.strerror}") from None
    times: list[float] = []
    rows: list[list[float]] = []
    with handle, _text_errors(path):
        reader = csv.reader(handle)
        header = tuple(c.strip() for c in next(reader, ()))
        if header != HAND_CSV_HEADER:
            raise RecordingError(
                f"{path}: line 1 must be the header {','.join(HAND_CSV_HEADER)}, found {','.join(header) or 'nothing'}"
            )
        for line_no, cells in enumerate(reader, start=2):
            if not cells or all(not c.strip() for c in cells):
                continue
            if len(cells) != len(HAND_CSV_HEADER):
                raise RecordingError(f"{path}:{line_no}: expected {len(HAND_CSV_HEADER)} columns, found {len(cells)}")
            try:
                t = float(cells[0])
                values = [float(c) if c.strip() else math.nan for c in cells[1:]]
            except ValueError:
                raise RecordingError(f"{path}:{line_no}: not a number in {','.join(cells)}") from None
            if not math.isfinite(t):
                raise RecordingError(f"{path}:{line_no}: time {cells[0]!r} is not a finite number")
            if times and t <= times[-1]:
                raise RecordingError(f"{path}:{line_no}: time {t} s does not increase (previous {times[-1]} s)")
            times.append(t)
            rows.append(values)
    if len(times) < 2:
        raise RecordingError(f"{path}: needs at least two samples to replay, found {len(times)}")
    data = np.asarray(rows, dtype=float)
    pos, quat = data[:, 0:3], data[:, 3:7]
    valid = np.all(np.isfinite(data), axis=1)
    norms = np.linalg.norm(np.where(valid[:, None], quat, 1.0), axis=1)
    valid &= norms > 1e-6
    quat = np.where(valid[:, None], quat / np.where(norms > 1e-6, norms, 1.0)[:, None], [0.0, 0.0, 0.0, 1.0])
    pos = np.where(valid[:, None], pos, 0.0)
    track = BodyTrack(pos_m=pos, quat_xyzw=quat, valid=valid)
    return Recording(times_s=np.asarray(times) - times[0], bodies={body: track}, source=str(path))


Reader = Callable[[Path, str], Recording]

RECORDING_FORMATS: Mapping[str, Reader] = {
    "hand_csv": read_hand_csv,
}


def detect_format(path: Path) -> str:
    """Guess a recording's format from its first line.

    Raises
    ------
    RecordingError
        When no registered format matches.
    """
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle, _text_errors(path):
            first = handle.readline().strip()
    except OSError as exc:
        raise RecordingError(f"cannot read recording {path}: {exc.strerror}") from None
    if tuple(c.strip() for c in first.split(",")) == HAND_CSV_HEADER:
        return "hand_csv"
    raise RecordingError(
        f"{path}: not a recording format this version reads (known: {', '.join(RECORDING_FORMATS)}); "
        f"a hand CSV starts with the header {','.join(HAND_CSV_HEADER)}"
    )


def load_recording(path: str | Path, *, format: str = "auto", body: str = "hand") -> Recording:
    """Load a recording, detecting its format unless given.

    Parameters
    ----------
    path : str or Path
    format : str
        ``"auto"`` or a key of :data:`RECORDING_FORMATS`.
    body : str
        Name for the body of single-body formats (the hand CSV).
    """
    path = Path(path)
    if format == "auto":
        format = detect_format(path)
    reader = RECORDING_FORMATS.get(format)
    if reader is None:
        raise RecordingError(f"unknown recording format {format!r}; known: auto, {', '.join(RECORDING_FORMATS)}")
    return reader(path, body)
