"""The generator: stale-code check, schema hash sensitivity, and spec validation errors."""

from __future__ import annotations

import copy
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tests.protocol.spec_model import PROTOCOL_DIR, SPEC, model

ROOT = PROTOCOL_DIR.parent
GENERATED = [
    "firmware/glove/include/swarmtouch_protocol.h",
    "host/swarmtouch/protocol.py",
    "protocol/vectors.json",
    "firmware/glove/test/test_protocol/protocol_vectors.inc",
]
RAW = tomllib.loads((PROTOCOL_DIR / "swarmtouch.toml").read_text())


def _check(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(PROTOCOL_DIR / "generate.py"), "--check", "--root", str(root)],
        capture_output=True, text=True,
    )


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """A copy of the spec and the generated files, as a repository would hold them."""
    (tmp_path / "protocol").mkdir()
    shutil.copy(PROTOCOL_DIR / "swarmtouch.toml", tmp_path / "protocol")
    for relative in GENERATED:
        (tmp_path / relative).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / relative, tmp_path / relative)
    return tmp_path


def test_committed_generated_code_matches_the_spec():
    result = _check(ROOT)
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("relative", GENERATED)
def test_check_fails_after_a_hand_edit_of_a_generated_file(tree: Path, relative: str):
    assert _check(tree).returncode == 0
    path = tree / relative
    path.write_text(path.read_text().replace("0", "1", 1))
    result = _check(tree)
    assert result.returncode == 1
    assert relative in result.stderr
    assert "never edited by hand" in result.stderr


def test_check_fails_when_the_spec_changes_without_regenerating(tree: Path):
    spec = tree / "protocol" / "swarmtouch.toml"
    spec.write_text(spec.read_text().replace("max_steps = 8", "max_steps = 7"))
    assert _check(tree).returncode == 1


def test_generator_is_deterministic(tree: Path):
    subprocess.run([sys.executable, str(PROTOCOL_DIR / "generate.py"), "--root", str(tree)], check=True, capture_output=True)
    assert all((tree / r).read_text() == (ROOT / r).read_text() for r in GENERATED)


def _edited(edit) -> dict:
    raw = copy.deepcopy(RAW)
    edit(raw)
    return raw


def _message(raw: dict, name: str) -> dict:
    return next(m for m in raw["messages"] if m["name"] == name)


@pytest.mark.parametrize(
    "edit",
    [
        pytest.param(lambda r: _message(r, "Play")["fields"][0].update(type="u16"), id="field type"),
        pytest.param(lambda r: _message(r, "Play")["fields"][1].update(name="repeats"), id="field name"),
        pytest.param(lambda r: _message(r, "Play")["fields"].append({"name": "extra", "type": "u8"}), id="field added"),
        pytest.param(lambda r: _message(r, "Ping").update(id=0x05), id="message id"),
        pytest.param(lambda r: r["patterns"][4]["steps"][0].update(level="mid"), id="pattern table"),
        pytest.param(lambda r: r["enums"]["NackReason"]["values"][0].update(value=9), id="enum value"),
        pytest.param(lambda r: r["constants"].update(max_steps=7), id="limit"),
        pytest.param(lambda r: _message(r, "GetStatus").update(reply="Calibration"), id="reply"),
        pytest.param(lambda r: _message(r, "Pong")["fields"][0].pop("echo"), id="echo"),
    ],
)
def test_changing_what_bytes_mean_changes_the_schema_hash(edit):
    assert model.parse(_edited(edit)).schema_hash != SPEC.schema_hash


def test_docs_and_pins_do_not_change_the_schema_hash():
    def edit(r):
        _message(r, "Play")["doc"] = "reworded"
        r["fingers"][0]["pin"] = 11
        r["constants"]["uart_baud"] = 115200

    assert model.parse(_edited(edit)).schema_hash == SPEC.schema_hash


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda r: _message(r, "Play")["fields"][0].update(type="u12"), "unknown type 'u12'"),
        (lambda r: _message(r, "Ping").update(id=0x10), "duplicate message id 0x10"),
        (lambda r: _message(r, "Ack").update(id=0x20), "outside the to_host range"),
        (lambda r: r["patterns"][0]["steps"].extend([{"fingers": [1], "level": "low"}] * 6), "1..max_steps"),
        (lambda r: r["patterns"][0]["steps"][0].update(level="loud"), "'loud' is not a level"),
        (lambda r: r["patterns"][0]["steps"][0].update(fingers=[1, 6]), "distinct finger numbers"),
        (lambda r: r["patterns"][1].update(name="CD"), "duplicate name"),
        (lambda r: r["fingers"][0].update(pin=4), "UNO PWM pins"),
        (lambda r: _message(r, "DefinePattern")["fields"].append({"name": "x", "type": "u8"}), "must be the last field"),
        (lambda r: _message(r, "Play")["fields"][0].update(type="u8[n_things]"), "neither a number nor a constant"),
        (lambda r: r["constants"].pop("watchdog_timeout_ms"), "missing key 'watchdog_timeout_ms'"),
        (lambda r: _message(r, "Status")["fields"].extend([{"name": f"pad{i}", "type": "u32"} for i in range(40)]), "exceeds the limit"),
        (lambda r: _message(r, "Play").pop("reply"), r"messages\[3\] \(Play\): missing key 'reply'"),
        (lambda r: _message(r, "Play").update(reply="Ack|Pong2"), r"'Pong2' is not a to_host message"),
        (lambda r: _message(r, "Play").update(reply="Stop"), r"'Stop' is not a to_host message"),
        (lambda r: _message(r, "Ack").update(reply="Ack"), r"only requests \(to_glove\) have a reply"),
        (lambda r: _message(r, "Play").update(reply="Identity"), "universal requests get universal replies"),
        (lambda r: _message(r, "GetStatus").update(reply="Pong"), r"Pong.nonce echoes 'nonce', which GetStatus lacks"),
        (lambda r: _message(r, "Ack")["fields"][0].update(echo="frame.crc"), r"use \"frame.seq\""),
        (lambda r: _message(r, "Ping")["fields"][0].update(echo="nonce"), "echo belongs on the fields of replies"),
        (lambda r: r["constants"].pop("retry_window_ms"), "missing key 'retry_window_ms'"),
    ],
)
def test_invalid_spec_is_rejected_with_a_message_that_says_where(edit, message):
    with pytest.raises(model.SpecError, match=message):
        model.parse(_edited(edit))


def test_generator_reports_a_spec_error_and_exits_2(tree: Path):
    spec = tree / "protocol" / "swarmtouch.toml"
    spec.write_text(spec.read_text().replace('type = "u32" }]', 'type = "u33" }]', 1))
    result = _check(tree)
    assert result.returncode == 2
    assert "unknown type 'u33'" in result.stderr


def test_the_spec_names_its_outputs_only_through_generate_py():
    """generate.py's OUTPUT_PATHS is the one list; the spec's header points to it (a list there went stale)."""
    import importlib.util

    module_spec = importlib.util.spec_from_file_location("generate_under_test", PROTOCOL_DIR / "generate.py")
    generate = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(generate)
    assert sorted(generate.OUTPUT_PATHS.values()) == sorted(GENERATED)
    header = (PROTOCOL_DIR / "swarmtouch.toml").read_text().split("[protocol]")[0]
    assert not any(path in header for path in GENERATED), "list the outputs in generate.py only"
    marked = {line.split()[0] for line in (ROOT / ".gitattributes").read_text().splitlines()
              if line.strip() and not line.startswith("#") and "linguist-generated" in line}
    assert marked == set(GENERATED), "mark every generated file (and only those) linguist-generated in .gitattributes"


def test_replies_come_from_the_spec_on_both_sides():
    from swarmtouch import protocol

    requests = [m for m in SPEC.all_messages if m.direction == "to_glove"]
    assert {cls.__name__: tuple(r.__name__ for r in replies) for cls, replies in protocol.REPLIES.items()} == {
        m.name: m.replies for m in requests}
    assert {c.__name__ for c in protocol.COMMANDS} == {"Play", "Stop", "DefinePattern", "TestMotor", "SetCalibration"}
    header = (ROOT / "firmware/glove/include/swarmtouch_protocol.h").read_text()
    line = next(x for x in header.splitlines() if "constexpr bool is_command" in x)
    assert sorted(part.split("::")[0].split()[-1] for part in line.split("||")) == sorted(c.__name__ for c in protocol.COMMANDS)
    assert f"RETRY_WINDOW_MS = {SPEC.constants['retry_window_ms']};" in header
