"""A demo flight's run.mcap in Foxglove's terms (issue 14): the well-known schemas, a scene per
tick with every drone, decodable messages, the config and versions as metadata, the config as an
attachment (runtime_testkit.check_run_files checks the channels of every fault-matrix run too)."""

from __future__ import annotations

import json

from mcap.reader import make_reader

from tests.runtime.runtime_testkit import DRONES, check_run_files

SCHEMAS = {"/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate", "/goals": "foxglove.PosesInFrame",
           "/drones/measured": "foxglove.PosesInFrame", "/log": "foxglove.Log",
           "/drones/state": "swarmtouch.drones.state", "/glove": "swarmtouch.glove", "/formation": "swarmtouch.formation",
           "/swarmtouch/tick": "swarmtouch.Tick", "/swarmtouch/event": "swarmtouch.Event"}


def test_the_demo_run_mcap_has_foxglove_channels_metadata_and_the_config(nominal_demo):
    run_dir = nominal_demo.result.run_dir
    check_run_files(run_dir)  # counts per tick, every drone in every SceneUpdate, all decodable
    with open(run_dir / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    assert topics == SCHEMAS
    config_text = (run_dir / "config.toml").read_text()
    assert metadata["config"]["config.toml"] == config_text
    resolved = json.loads(metadata["config"]["resolved.json"])
    assert resolved["loop"]["rate_hz"] == 80.0 and resolved["loop"]["hand_lost_hold_s"] > 0 and [d["name"] for d in resolved["drones"]] == list(DRONES)
    assert "drones" in metadata["versions"] and "foxglove-sdk" in metadata["versions"]
    assert attachments == {"config.toml": config_text.encode()}


def test_the_scene_follows_the_flight_and_the_log_holds_every_event(nominal_demo):
    from tests.runtime.runtime_testkit import foxglove_messages

    messages = foxglove_messages(nominal_demo.result.run_dir / "run.mcap")
    frames = {t.child_frame_id for tf in messages["/tf"] for t in tf.transforms}
    assert set(DRONES) | {"hand"} <= frames
    flying = [u for u in messages["/scene"] if any(e.id == "links" and e.lines for e in u.entities)]
    assert len(flying) > 0.5 * len(messages["/scene"])  # links drawn while every drone and the hand are tracked
    colours = {(round(line.color.r, 2)) for u in flying for e in u.entities if e.id == "links" for line in e.lines}
    assert len(colours) > 3, "links are not coloured by stretch"
    arrows = [e for u in messages["/scene"] for e in u.entities if e.id == "hand" and e.arrows]
    assert arrows, "the hand never had a velocity arrow"
    logs = [m.message for m in messages["/log"]]
    assert any(line.startswith("phase") and "guidance" in line for line in logs)
    state = messages["/drones/state"][-1]["drones"]
    assert set(state) == set(DRONES) and all(s["link"] != "unknown" for s in state.values())
    assert any(m.get("pattern_sent") for m in messages["/glove"])
    speeds = [m["hand_speed_mps"] for m in messages["/formation"] if m["hand_speed_mps"] is not None]
    assert max(speeds) > 0.5  # the sweep
    assert any(m["deviation_pct"] is not None and m["link_stretch_m"]["cf1_hand"] for m in messages["/formation"])
