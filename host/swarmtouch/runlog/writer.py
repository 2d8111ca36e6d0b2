"""Write a run directory as the run goes, so a crash or Ctrl-C loses nothing.

Layout of ``runs/<stamp>-<name>/``:

- ``config.toml``: the configuration the run used, verbatim;
- ``versions.json``: SwarmTouch, protocol schema, Python and library versions;
- ``ticks.csv``: one row per control tick (columns named with units, e.g. ``hand_vx_mps``);
- ``events.jsonl``: phase changes, faults, patterns sent, glove events, one JSON object a line,
  flushed every event;
- ``run.mcap``: the same ticks and events for Foxglove / PlotJuggler (JSON-encoded messages on
  ``/swarmtouch/tick`` and ``/swarmtouch/event``), and, given a scene builder, Foxglove's
  well-known messages for its 3D, Plot and Log panels (:mod:`swarmtouch.foxglove.scene`:
  protobuf-encoded with the schemas of ``foxglove-sdk``), metadata ``config`` and ``versions``
  and the config as an attachment ``config.toml``; a chunk is written at least every
  :data:`MCAP_FLUSH_S`, the summary and index on close (a killed run's file has its chunks but
  no index; :func:`swarmtouch.runlog.reader.mcap_messages` reads it);
- ``summary.json``: written on close.

Writing happens on a background thread, so the control loop only hands a row over; the thread
writes and flushes whatever has queued up (every few ticks at most), and ``close()`` drains the
queue. An exception or Ctrl-C therefore loses nothing; a hard kill (SIGKILL) loses at most the
last fraction of a second of ``ticks.csv`` and ``events.jsonl`` and at most the last
:data:`MCAP_FLUSH_S` of ``run.mcap``.
"""

from __future__ import annotations

import csv
import json
import platform
import queue
import threading
import time
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping, Sequence

from mcap.writer import Writer as McapWriter

from swarmtouch.runlog.tick_format import TickFormat, json_value

TICK_TOPIC = "/swarmtouch/tick"
EVENT_TOPIC = "/swarmtouch/event"
#: The longest ``run.mcap`` holds messages in memory [s]. A chunk per half second is about 40
#: ticks (~60 kB for the demo's four drones): the per-chunk overhead (record headers and one
#: message index) is under 1 % of that, and a hard kill loses at most this much.
MCAP_FLUSH_S = 0.5
_PACKAGES = ("swarmtouch", "numpy", "scipy", "cflib", "natnet", "digi-xbee", "pyserial", "mcap", "foxglove-sdk")


def new_run_dir(root: Path, name: str) -> Path:
    """Create ``root/<UTC stamp>-<name>`` (never reusing an existing directory)."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    root.mkdir(parents=True, exist_ok=True)
    for suffix in [""] + [f"-{i}" for i in range(1, 1000)]:
        path = root / f"{stamp}-{name}{suffix}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise FileExistsError(f"could not create a new run directory under {root}")


def versions() -> dict[str, Any]:
    """Versions of SwarmTouch (and its git commit), its protocol, Python and every installed package.

    The drones' and the glove's firmware are added once they are connected
    (:func:`swarmtouch.provenance.add_to_json`).
    """
    from swarmtouch import protocol
    from swarmtouch.provenance import software_versions

    out: dict[str, Any] = {"python": platform.python_version(), "platform": platform.platform(),
                           "protocol_schema": f"0x{protocol.SCHEMA_HASH:08X}"}
    for package in _PACKAGES:
        try:
            out[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            out[package] = "not installed"
    return {**out, **software_versions()}


class RunLogWriter:
    """Appends ticks and events to a run directory.

    Parameters
    ----------
    path : Path
        The run directory (see :func:`new_run_dir`).
    columns : sequence of str
        Tick columns, in the order :meth:`tick` receives values.
    config_text : str
        The run's configuration, stored verbatim as ``config.toml``.
    clock_ns : callable, optional
        Wall-clock time for MCAP log times [ns since the epoch].
    scene : SceneBuilder, optional
        Adds the Foxglove channels (:mod:`swarmtouch.foxglove.scene`), built on the writer thread.
    resolved_config : str, optional
        The config with every default filled in (JSON), for the ``config`` metadata record.

    Attributes
    ----------
    live : object or None
        Set to a :class:`swarmtouch.foxglove.live.LiveServer` to send every message written to
        ``run.mcap`` also to Foxglove over WebSocket (from the writer thread).
    """

    def __init__(self, path: Path, columns: Sequence[str], config_text: str, *, clock_ns=time.time_ns,
                 scene: Any = None, resolved_config: str | None = None) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        if len(set(self.columns)) != len(self.columns):
            raise ValueError("tick columns must be unique")
        self._clock_ns = clock_ns
        (self.path / "config.toml").write_text(config_text)
        (self.path / "versions.json").write_text(json.dumps(versions(), indent=1) + "\n")
        self._ticks_file = open(self.path / "ticks.csv", "w", newline="")
        self._ticks = csv.writer(self._ticks_file)
        self._ticks.writerow(self.columns)
        self._format = TickFormat(self.columns)
        self._ticks_file.flush()
        self._events_file = open(self.path / "events.jsonl", "w")
        self._mcap_file = open(self.path / "run.mcap", "wb")
        self._mcap = McapWriter(self._mcap_file)
        self._mcap.start(profile="", library="swarmtouch")
        tick_schema = {"type": "object", "properties": {c: {"type": ["number", "string", "null"]} for c in self.columns}}
        event_schema = {"type": "object", "properties": {"t_s": {"type": "number"}, "kind": {"type": "string"}}}
        self._tick_channel = self._channel(TICK_TOPIC, "swarmtouch.Tick", tick_schema)
        self._event_channel = self._channel(EVENT_TOPIC, "swarmtouch.Event", event_schema)
        self._scene = scene
        self._topic_channels: dict[str, tuple] = {}
        self.live: Any = None
        self.scene_error: BaseException | None = None
        if scene is not None:
            now = self._clock_ns()
            resolved = {"resolved.json": resolved_config} if resolved_config is not None else {}
            self._mcap.add_metadata("config", {"config.toml": config_text, **resolved})
            self._mcap.add_attachment(now, now, "config.toml", "application/toml", config_text.encode())
        self._sequence = 0
        self.ticks_written = 0
        self.events_written = 0
        self._closed = False
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._write_loop, name="runlog-writer", daemon=True)
        self._thread.start()

    def _channel(self, topic: str, name: str, schema: dict) -> int:
        schema_id = self._mcap.register_schema(name, "jsonschema", json.dumps(schema).encode())
        return self._mcap.register_channel(topic, "json", schema_id)

    def _publish(self, channel: int, log_time_ns: int, record: Mapping[str, Any]) -> None:
        self._sequence += 1
        self._mcap.add_message(channel, log_time_ns, json.dumps(record).encode(), log_time_ns, self._sequence)

    def _publish_object(self, topic: str, log_time_ns: int, message: Any) -> None:
        """Write a Foxglove message object (or a dict, as JSON) and hand it to the live server."""
        known = self._topic_channels.get(topic)
        if known is None:  # registered on first use: the schema lands just before its first message
            if isinstance(message, dict):
                from swarmtouch.foxglove.scene import json_schema

                schema = (f"swarmtouch{topic.replace('/', '.')}", "jsonschema", json.dumps(json_schema(topic)).encode())
            else:
                sdk_schema = message.get_schema()
                schema = (sdk_schema.name, sdk_schema.encoding, sdk_schema.data)
            encoding = "json" if isinstance(message, dict) else schema[1]
            schema_id = self._mcap.register_schema(*schema)
            known = self._topic_channels[topic] = (self._mcap.register_channel(topic, encoding, schema_id), encoding, schema)
        channel, encoding, schema = known
        data = json.dumps(message).encode() if isinstance(message, dict) else message.encode()
        self._sequence += 1
        self._mcap.add_message(channel, log_time_ns, data, log_time_ns, self._sequence)
        if self.live is not None:
            self.live.log(topic, encoding, schema, data, log_time_ns)

    def tick(self, values: Sequence[Any], extra: Any = None) -> None:
        """Queue one tick; ``values`` in the order of :attr:`columns` (never blocks on I/O).

        ``extra`` is the tick's :class:`~swarmtouch.foxglove.scene.TickExtra` (for the scene).
        """
        if len(values) != len(self.columns):
            raise ValueError(f"tick has {len(values)} values for {len(self.columns)} columns")
        self._check()
        self._queue.put(("tick", self._clock_ns(), (values, extra)))

    def event(self, t_s: float, kind: str, **fields: Any) -> None:
        """Queue one event (``kind`` like ``"phase"``, ``"pattern"``, ``"fault"``)."""
        self._check()
        record = {"t_s": round(t_s, 6), "kind": kind, **{k: json_value(v) for k, v in fields.items()}}
        self._queue.put(("event", self._clock_ns(), record))

    def flush(self) -> None:
        """Wait until everything queued so far is on disk."""
        done = threading.Event()
        self._queue.put(("flush", 0, done))
        done.wait()
        self._check()

    def _check(self) -> None:
        if self._error is not None:
            raise RuntimeError(f"run log {self.path}: writing failed: {self._error}") from self._error

    def _write_loop(self) -> None:
        mcap_flushed = time.monotonic()
        while True:
            try:
                batch = [self._queue.get(timeout=MCAP_FLUSH_S)]
            except queue.Empty:
                batch = []
            while True:  # everything that queued up meanwhile, then one flush
                try:
                    batch.append(self._queue.get_nowait())
                except queue.Empty:
                    break
            stop = False
            try:
                for kind, stamp, item in batch:
                    if kind == "tick":
                        self._write_tick(stamp, *item)
                    elif kind == "event":
                        self._events_file.write(json.dumps(item) + "\n")
                        self._publish(self._event_channel, stamp, item)
                        if self._scene is not None:
                            self._guarded(self._publish_event_objects, stamp, item)
                        self.events_written += 1
                    elif kind == "stop":
                        stop = True
                self._ticks_file.flush()
                self._events_file.flush()
                if any(k == "flush" for k, _, _ in batch) or time.monotonic() - mcap_flushed >= MCAP_FLUSH_S:
                    self._mcap.flush()  # finishes the chunk in progress and writes it out
                    mcap_flushed = time.monotonic()
            except BaseException as exc:  # reported to the writer's caller, never lost silently
                self._error = exc
            for kind, _, item in batch:
                if kind == "flush":
                    item.set()
            if stop:
                return

    def _write_tick(self, stamp: int, values: Sequence[Any], extra: Any) -> None:
        """One tick to ``ticks.csv``, ``/swarmtouch/tick`` and the Foxglove channels (writer thread)."""
        line, record = self._format.line_and_json(values)
        self._ticks_file.write(line)
        self._sequence += 1
        self._mcap.add_message(self._tick_channel, stamp, record.encode(), stamp, self._sequence)
        if self._scene is not None and extra is not None:
            self._guarded(self._publish_scene, values, extra, stamp)
        self.ticks_written += 1

    def _publish_scene(self, values: Sequence[Any], extra: Any, stamp: int) -> None:
        for topic, message in self._scene.messages(values, extra, stamp):
            self._publish_object(topic, stamp, message)

    def _guarded(self, publish, *args) -> None:
        """The Foxglove channels are extra: if they fail, they stop (one event says why), the log goes on."""
        try:
            publish(*args)
        except Exception as exc:  # noqa: BLE001 - ticks.csv, events.jsonl and the tick channel matter more
            self._scene = None
            self.scene_error = exc
            self._events_file.write(json.dumps({"kind": "fault", "text": f"Foxglove channels stopped: {exc!r}"}) + "\n")

    def _publish_event_objects(self, stamp: int, record: Mapping[str, Any]) -> None:
        from swarmtouch.foxglove.scene import GLOVE_TOPIC, LOG_TOPIC, glove_event_message, log_message

        self._publish_object(LOG_TOPIC, stamp, log_message(record, stamp))
        glove = glove_event_message(record)
        if glove is not None:
            self._publish_object(GLOVE_TOPIC, stamp, glove)

    def close(self, summary: Mapping[str, Any] | None = None) -> None:
        """Drain the queue, write ``summary.json`` and finalise the files (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(("stop", 0, None))
        self._thread.join()
        if summary is not None:
            (self.path / "summary.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
        if self._scene is not None:  # at the end: the drones' and the glove's firmware are in by now
            found = json.loads((self.path / "versions.json").read_text())
            self._mcap.add_metadata("versions", {k: v if isinstance(v, str) else json.dumps(v) for k, v in found.items()})
        self._mcap.finish()
        for f in (self._mcap_file, self._ticks_file, self._events_file):
            f.close()
        self._check()

    def __enter__(self) -> "RunLogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
