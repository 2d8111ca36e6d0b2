"""run.mcap's Foxglove channels, written by the run log's thread from synthetic ticks (the
demo's flight checks them end to end in tests/runtime/test_foxglove_run.py)."""

from __future__ import annotations

import json
import math

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from swarmtouch.foxglove.scene import SceneBuilder, TickExtra
from swarmtouch.controller.formation import rhombus
from swarmtouch.runlog import RunLogWriter, mcap_messages, new_run_dir
from swarmtouch.runtime import record

FORMATION = rhombus()


class JsonDecoders:
    """The mcap reader's decoder factory for JSON channels (protobuf: mcap_protobuf's)."""

    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def _row(k: int) -> list:
    n = FORMATION.n_drones
    pos = np.asarray(FORMATION.nominal_m) + (0.01 * k, 0.0, 1.0)
    return record.row(record.TickState(t_s=k / 80, phase="guidance", hand_pos_m=np.array([0.0, 0.01 * k, 1.2]),
                                       drone_pos_m=pos, goals_m=pos + 0.02, controller=None,
                                       pattern_sent="stretch" if k == 5 else "", latency_ms=1.0, period_ms=12.5,
                                       overrun=False), FORMATION)


def _scene(columns):
    return SceneBuilder(columns, FORMATION.drones, [(link.child, link.parent) for link in FORMATION.links],
                        ((-2.0, -2.0, 0.0), (2.0, 2.0, 2.5)))


def test_every_tick_has_transforms_scene_entities_poses_and_state(tmp_path):
    columns = record.columns(FORMATION)
    log = RunLogWriter(new_run_dir(tmp_path, "fox"), columns, 'name = "fox"\n', scene=_scene(columns))
    quat = [[0.0, 0.0, 0.0, 1.0]] * FORMATION.n_drones
    for k in range(40):
        log.tick(_row(k), TickExtra(quat, None, {}, ("airborne",) * 4, (3.9, 3.8, math.nan, 3.7)))
    log.event(0.1, "fault", text="something")
    log.close({})
    with open(log.path / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoders()])
        summary = reader.get_summary()
        schemas = {s.name for s in summary.schemas.values()}
        assert {"foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.PosesInFrame", "foxglove.Log"} <= schemas
        by_topic: dict[str, list] = {}
        for _, channel, _, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append(decoded)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = [a.name for a in reader.iter_attachments()]
    assert len(by_topic["/scene"]) == len(by_topic["/tf"]) == len(by_topic["/goals"]) == 40
    for update in by_topic["/scene"]:
        ids = {e.id for e in update.entities}
        assert {f"drone/{d}" for d in FORMATION.drones} <= ids and {f"goal/{d}" for d in FORMATION.drones} <= ids
        assert {"links", "hand", "geofence"} <= ids
    assert {t.child_frame_id for t in by_topic["/tf"][0].transforms} == set(FORMATION.drones) | {"hand"}
    assert len(by_topic["/drones/measured"][-1].poses) == 4
    assert by_topic["/drones/state"][0]["drones"]["cf1"]["vbat_v"] == 3.9
    assert by_topic["/drones/state"][0]["drones"]["cf3"]["vbat_v"] is None
    assert [m["pattern_sent"] for m in by_topic["/glove"]] == ["stretch"]
    assert by_topic["/formation"][-1]["hand_speed_mps"] is None  # no controller tick: no estimate
    assert set(by_topic["/formation"][-1]["link_stretch_m"]) == {f"{l.child}_{l.parent}" for l in FORMATION.links}
    assert any("something" in m.message for m in by_topic["/log"])
    assert metadata["config"] == {"config.toml": 'name = "fox"\n'}
    assert "swarmtouch" in metadata["versions"]
    assert attachments == ["config.toml"]
    # The JSON channels read back as before (the plots read the tick channel).
    assert sum(1 for topic, _ in mcap_messages(log.path / "run.mcap") if topic == "/swarmtouch/tick") == 40


def test_a_failing_scene_stops_the_foxglove_channels_and_not_the_log(tmp_path):
    columns = record.columns(FORMATION)
    log = RunLogWriter(new_run_dir(tmp_path, "fox"), columns, "", scene=_scene(columns))
    log.tick(_row(0), "not a TickExtra")
    log.tick(_row(1), "not a TickExtra")
    log.close({})
    assert log.scene_error is not None
    events = [json.loads(line) for line in (log.path / "events.jsonl").read_text().splitlines()]
    assert events[0]["kind"] == "fault" and "Foxglove channels stopped" in events[0]["text"]
    assert sum(1 for topic, _ in mcap_messages(log.path / "run.mcap") if topic == "/swarmtouch/tick") == 2


def _decoded(message):
    """A foxglove-sdk message read back through its protobuf schema, as a reader would."""
    from mcap.records import Schema

    schema = message.get_schema()
    decode = DecoderFactory().decoder_for("protobuf", Schema(id=1, name=schema.name, encoding=schema.encoding,
                                                             data=schema.data))
    return decode(message.encode())


def test_obstacles_are_cylinders_where_the_config_or_the_mocap_puts_them():
    from swarmtouch.obstacle_field import ObstacleSpec

    columns = record.columns(FORMATION)
    fixed = ObstacleSpec(name="pole", radius_m=0.2, center_m=(1.0, 0.5), height_m=1.8)
    moving = ObstacleSpec(name="box", radius_m=0.3, body="box_body")
    scene = SceneBuilder(columns, FORMATION.drones, [(link.child, link.parent) for link in FORMATION.links],
                         ((-2.0, -2.0, 0.0), (2.0, 2.0, 2.5)), [fixed, moving])
    quat = [[0.0, 0.0, 0.0, 1.0]] * FORMATION.n_drones
    unseen = {t: _decoded(m) for t, m in scene.messages(_row(0), TickExtra(quat), 0) if not isinstance(m, dict)}
    seen = {t: _decoded(m) for t, m in scene.messages(_row(1), TickExtra(quat, obstacle_pos_m={"box_body": (-1.0, 0.2, 0.4)}), 1)
            if not isinstance(m, dict)}
    cylinders = lambda update: {e.id: e.cylinders[0] for e in update.entities if e.cylinders}  # noqa: E731
    assert set(cylinders(unseen["/scene"])) == {"obstacle/pole"}  # the moving one is not seen yet
    pole, box = cylinders(seen["/scene"])["obstacle/pole"], cylinders(seen["/scene"])["obstacle/box"]
    assert (pole.pose.position.x, pole.pose.position.y, pole.size.x, pole.size.z) == (1.0, 0.5, 0.4, 1.8)
    assert (box.pose.position.x, box.pose.position.y) == (-1.0, 0.2) and box.size.x == 0.6
    assert "obstacle/box" in {t.child_frame_id for t in seen["/tf"].transforms}
