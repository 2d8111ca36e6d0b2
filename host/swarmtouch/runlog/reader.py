"""Read a run directory back into arrays."""

from __future__ import annotations

import csv
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


class RunLogError(ValueError):
    """A run directory is missing or unreadable; the message says which file."""


@dataclass
class RunData:
    """A run, as written by :class:`~swarmtouch.runlog.writer.RunLogWriter`.

    Attributes
    ----------
    path : Path
        The run directory.
    ticks : dict of str to ndarray
        One array per tick column: float for numeric columns (empty cells are NaN), object
        arrays of str otherwise.
    events : list of dict
        The events, in order.
    config : dict
        The parsed ``config.toml``.
    summary : dict
        ``summary.json`` if the run closed cleanly, else empty.
    """

    path: Path
    ticks: dict[str, np.ndarray]
    events: list[dict[str, Any]]
    config: dict[str, Any]
    summary: dict[str, Any] = field(default_factory=dict)

    def events_of(self, kind: str) -> list[dict[str, Any]]:
        """The events of one kind, in order."""
        return [e for e in self.events if e.get("kind") == kind]

    def column(self, name: str) -> np.ndarray:
        """A tick column; raises :class:`RunLogError` naming the columns there are."""
        try:
            return self.ticks[name]
        except KeyError:
            raise RunLogError(f"{self.path}: no tick column {name!r} (have: {', '.join(self.ticks)})") from None


def _column(values: list[str]) -> np.ndarray:
    try:
        return np.array([float(v) if v != "" else np.nan for v in values], dtype=float)
    except ValueError:
        return np.array(values, dtype=object)


def mcap_records(path: Path) -> list[tuple[Any, Any, Any]]:
    """Every ``(schema, channel, message)`` record of a ``run.mcap``, in file order, also from a
    killed run.

    A run killed hard (SIGKILL, power loss) leaves a file with its chunks but without the
    summary, index and footer that ``mcap.reader.make_reader`` seeks to. The file is then read
    front to back as a stream; the messages of every complete chunk are returned and a record
    cut short at the end is dropped (Foxglove and ``mcap recover`` do the same).
    """
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader

    out: list[tuple[Any, Any, Any]] = []
    with open(path, "rb") as f:
        try:
            for record in NonSeekingReader(f).iter_messages(log_time_order=False):
                out.append(record)
        except EndOfFile:
            pass  # the file ends inside a record: everything before it is kept
    return out


def mcap_messages(path: Path) -> list[tuple[str, dict[str, Any]]]:
    """Every JSON ``(topic, message)`` of a ``run.mcap`` (ticks, events, drone state, glove), in
    file order, also from a killed run (:func:`mcap_records`); the protobuf-encoded Foxglove
    messages are left out."""
    return [(channel.topic, json.loads(message.data)) for _, channel, message in mcap_records(path)
            if channel.message_encoding == "json"]


def load_run(path: Path) -> RunData:
    """Load a run directory; tolerates a run that crashed (no summary, last line partial)."""
    path = Path(path)
    ticks_path = path / "ticks.csv"
    if not ticks_path.exists():
        raise RunLogError(f"{path} is not a SwarmTouch run directory (no ticks.csv)")
    with open(ticks_path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise RunLogError(f"{ticks_path} is empty: the run stopped before writing its header")
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    ticks = {name: _column([r[i] for r in body]) for i, name in enumerate(header)}
    events = []
    events_path = path / "events.jsonl"
    if events_path.exists():
        for line in events_path.read_text().splitlines():
            try:
                events.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a line cut short by a crash
    config = tomllib.loads((path / "config.toml").read_text()) if (path / "config.toml").exists() else {}
    summary_path = path / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    return RunData(path, ticks, events, config, summary)
