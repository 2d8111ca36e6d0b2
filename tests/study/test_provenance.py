"""``study run``'s record of how a session was run: the training phase, a scored practice block
kept out of the analysis, plan.json's settings, glove and software, per-participant keys and a
balanced Latin-square order. A real process on a pty against the glove emulator."""

from __future__ import annotations

import collections
import csv
import json
import subprocess
from pathlib import Path

import pytest

from swarmtouch import cli, protocol
from swarmtouch.study.design import trial_order, williams_square
from swarmtouch.study.patterns import StudyPatternError, resolve_keys
from swarmtouch.study.sitting import counterbalance_number, practice_order

from tests.study.pty_driver import PtyCommand


SHORT = """
[[patterns]]
slot = 0
name = "rise"
steps = [{ fingers = [3], level = "low", duration_ms = 60, gap_ms = 40 }]

[[patterns]]
slot = 1
name = "fall"
steps = [{ fingers = [1, 5], level = "high", duration_ms = 60, gap_ms = 40 }]

[[patterns]]
slot = 2
name = "flat"
steps = [{ fingers = [2, 4], level = "mid", duration_ms = 80, gap_ms = 40 }]
"""
NAMES = ("rise", "fall", "flat")
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def pattern_file(tmp_path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def answer(command: PtyCommand, label: str, key_of: dict, order, stop: str) -> int:
    count = 0
    while True:
        match = command.expect(rf"{label} (\d+)/(\d+): which pattern\? |{stop}")
        if match.group(0) == stop:
            return count
        command.type(key_of[order[int(match.group(1)) - 1]])
        count += 1


def test_session_records_training_practice_settings_glove_and_software(commands, pattern_file, tmp_path, capsys):
    run = commands("study", "run", "--subject", "P2", "--sim", "--pattern-file", str(pattern_file), "--repeats", "2",
                   "--order", "latin", "--keys", "rotate", "--practice", "4", "--seed", "9", "--iti-ms", "120",
                   "--data-dir", "data")
    run.expect("end training")
    run.type("2")  # --keys rotate for participant 2: 123 shifted by one, so rise 2, fall 3, flat 1
    run.expect("feeling rise")
    run.type("a")
    for name in NAMES:
        run.expect(f"feeling {name}")
    run.type("\n")
    run.expect("Practice: 4 trials with the right answer shown")
    run.expect("Answer keys:  2 rise   3 fall   1 flat")
    run.expect("Press Enter to start")
    run.type("\n")
    plan = json.loads((tmp_path / "data" / "P2_1.plan.json").read_text())
    key_of = {p["name"]: p["key"] for p in plan["patterns"]}
    assert key_of == {"rise": "2", "fall": "3", "flat": "1"}
    practice = tuple(plan["practice_order"])
    assert answer(run, "practice", key_of, practice, "end of practice") == 4
    run.expect("Press Enter to start")
    run.type("\n")
    order = tuple(plan["order"])
    assert answer(run, "trial", key_of, order, "done.") == 6
    assert run.wait() == 0, run.stderr()
    practice_screen, trials_screen = run.screen.split("end of practice")
    assert practice_screen.count("   right") == 4 and "   right" not in trials_screen  # answers shown in practice only

    # the order: a balanced Latin square from participant 2's row; the practice block balanced too
    assert order == trial_order(list(NAMES), 2, 0, "latin", row=1) and plan["order_mode"] == "latin"
    assert plan["counterbalance"] == 2 and sorted(collections.Counter(practice).values()) == [1, 1, 2]
    # plan.json: settings, glove, software
    assert plan["iti_ms"] == 120 and plan["feedback"] is False
    assert plan["glove"]["firmware"] == ".".join(map(str, protocol.FIRMWARE_VERSION))
    assert plan["glove"]["schema_hash"] == f"0x{protocol.SCHEMA_HASH:08X}"
    calibration = plan["glove"]["calibration"]
    defaults = {level.name: level.default_duty for level in protocol.LEVELS if level.value}
    assert calibration["duty_by_motor"] == [defaults] * 5 and calibration["source"] == "defaults"
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert plan["software"]["git_commit"] == head and isinstance(plan["software"]["git_dirty"], bool)
    assert plan["software"]["python"] and plan["software"]["swarmtouch"]
    # training: what was felt, how often, how long
    lines = [json.loads(line) for line in (tmp_path / "data" / "P2_1.training.jsonl").read_text().splitlines()]
    plays = [line for line in lines if line["kind"] == "play"]
    assert [(p["pattern"], p["via"]) for p in plays] == [("rise", "key"), ("rise", "all"), ("fall", "all"),
                                                         ("flat", "all")]
    duration_ms = {"rise": 100.0, "fall": 100.0, "flat": 120.0}
    for p in plays:  # a key may cut a play short (the typed 'a' and Enter race the patterns' ends)
        assert 0 < p["felt_ms"] <= duration_ms[p["pattern"]]
        assert not p["whole"] or p["felt_ms"] == duration_ms[p["pattern"]]
    assert plays[2]["whole"]  # fall: nothing typed while it played
    summary = lines[-1]
    assert summary["kind"] == "summary" and summary["patterns"]["rise"]["plays"] == 2
    assert summary["patterns"]["flat"] == {"plays": 1, "whole": int(plays[-1]["whole"]), "felt_ms": plays[-1]["felt_ms"]}
    assert plan["training"] == [summary]
    # the practice block: its own CSV, left out of the analysis
    practice_rows = rows(tmp_path / "data" / "P2_1.practice.csv")
    assert tuple(r["pattern"] for r in practice_rows) == practice and all(r["correct"] == "1" for r in practice_rows)
    assert len(rows(tmp_path / "data" / "P2_1.csv")) == 6
    capsys.readouterr()
    assert cli.main(["study", "analyze", str(tmp_path / "data"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["trials"] == 6
    assert cli.main(["study", "analyze", str(tmp_path / "data" / "P2_1.practice.csv")]) == 1  # a data error
    assert "is a practice block: practice trials are not analysed" in capsys.readouterr().err


def test_a_resumed_sitting_is_added_to_the_plan(commands, pattern_file, tmp_path):
    first = commands("study", "run", "--subject", "S7", "--sim", "--pattern-file", str(pattern_file), "--repeats", "1",
                     "--seed", "4", "--no-training", "--iti-ms", "100", "--data-dir", "data")
    first.expect("Press Enter to start")
    first.type("\n")
    first.expect(r"trial 1/3: which pattern\? ")
    first.type("q")
    assert first.wait() == 1
    second = commands("study", "run", "--subject", "S7", "--resume", "--sim", "--iti-ms", "250", "--feedback",
                      "--no-training", "--data-dir", "data")
    second.expect("Press Enter to start")
    second.type("q")
    second.wait()
    plan = json.loads((tmp_path / "data" / "S7_1.plan.json").read_text())
    assert plan["iti_ms"] == 100 and plan["feedback"] is False  # the first sitting
    (resumed,) = plan["resumed"]
    assert resumed["iti_ms"] == 250 and resumed["feedback"] is True and resumed["first_trial"] == 1
    assert resumed["glove"]["firmware"] == plan["glove"]["firmware"] and resumed["software"]["git_commit"]
    assert not (tmp_path / "data" / "S7_1.training.jsonl").exists()


def test_latin_order_needs_a_counterbalancing_number(tmp_path, capsys):
    code = cli.main(["study", "run", "--subject", "anna", "--sim", "--order", "latin", "--data-dir", str(tmp_path)])
    assert code == 2 and "--order latin needs the participant's --counterbalance number" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # refused before anything was started or written


# ---------------------------------------------------------------------------------- the pure parts


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7])
def test_williams_squares_are_balanced_latin_squares(n):
    square = williams_square(n)
    assert len(square) == (n if n % 2 == 0 else 2 * n)
    assert all(sorted(row) == list(range(n)) for row in square)
    positions = collections.Counter((i, c) for row in square for i, c in enumerate(row))
    assert set(positions.values()) == {len(square) // n} and len(positions) == n * n  # every position equally
    neighbours = collections.Counter((a, b) for row in square for a, b in zip(row, row[1:]))
    assert len(neighbours) == n * (n - 1) and len(set(neighbours.values())) == 1  # carry-over balanced


def test_latin_orders_differ_by_participant_and_never_repeat_a_pattern():
    names = ["CD", "CI", "CC", "ED", "EI", "EC"]
    orders = [trial_order(names, 10, 0, "latin", row=r) for r in range(6)]
    assert len(set(orders)) == 6
    for order in orders:
        assert collections.Counter(order) == {n: 10 for n in names}
        assert all(a != b for a, b in zip(order, order[1:]))
    firsts = collections.Counter(order[0] for order in orders)
    assert firsts == {n: 1 for n in names}  # across 6 participants each pattern starts once


def test_key_mappings():
    names = ["CD", "CI", "CC"]
    assert resolve_keys(None, names) is None and resolve_keys("fjk", names) == "fjk"
    assert resolve_keys("CI=j,CD=f,cc=k", names) == "fjk"
    assert [resolve_keys("rotate", names, n) for n in (1, 2, 3, 4)] == ["123", "231", "312", "123"]
    with pytest.raises(StudyPatternError, match="no key for CC"):
        resolve_keys("CD=f,CI=j", names)
    with pytest.raises(StudyPatternError, match="XX not among the patterns"):
        resolve_keys("CD=f,CI=j,CC=k,XX=l", names)
    with pytest.raises(StudyPatternError, match="needs the participant's --counterbalance"):
        resolve_keys("rotate", names, None)
    assert [counterbalance_number("P3", None), counterbalance_number("S012", None), counterbalance_number("x", None),
            counterbalance_number("P3", 5)] == [3, 12, None, 5]


def test_practice_order_is_as_balanced_as_its_length_allows():
    assert practice_order(["a", "b", "c"], 0, 1) == ()
    order = practice_order(["a", "b", "c"], 7, 1)
    assert len(order) == 7 and sorted(collections.Counter(order).values()) == [2, 2, 3]
    assert all(x != y for x, y in zip(order, order[1:]))


def test_a_stopped_practice_block_continues_where_it_stopped(tmp_path):
    from swarmtouch.study.patterns import study_patterns
    from swarmtouch.study.session import SessionPlan, TrialRecord
    from swarmtouch.study.sitting import open_practice, practice_path

    patterns = study_patterns(["CD", "EI"])
    plan = SessionPlan("P1", "1", 3, 1, "shuffled", ("CD", "EI"), patterns, "2026-01-01T00:00:00",
                       practice_order=("EI", "CD", "EI"))
    csv_path = tmp_path / "P1_1.csv"
    first = open_practice(csv_path, plan)
    first.append(TrialRecord("P1", "1", 1, "EI", "CD", 900.0, "t", "1", 5))
    first.close()
    again = open_practice(csv_path, plan)
    assert again.next_trial == 2 and [r.response for r in again.completed] == ["CD"]
    for number, pattern in ((2, "CD"), (3, "EI")):
        again.append(TrialRecord("P1", "1", number, pattern, pattern, 800.0, "t", "1", 1))
    again.close()
    assert open_practice(csv_path, plan) is None  # complete: nothing more to run
    assert len(rows(practice_path(csv_path))) == 3
    assert open_practice(csv_path, SessionPlan("P1", "1", 3, 1, "shuffled", ("CD", "EI"), patterns, "x")) is None
