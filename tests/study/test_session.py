"""Session files: the plan and the CSV, appended durably, resumed exactly, never overwritten."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import pytest

from swarmtouch.study.design import trial_order
from swarmtouch.study.patterns import study_patterns
from swarmtouch.study.session import (CSV_COLUMNS, CSV_COLUMNS_V1, SessionError, SessionLog, SessionPlan, TrialRecord,
                                     session_paths)


def make_plan(subject="S1", session="1") -> SessionPlan:
    patterns = study_patterns(["CD", "EI", "EC"])
    order = trial_order([p.name for p in patterns], 2, seed=9)
    return SessionPlan(subject, session, 9, 2, "shuffled", order, patterns, "2026-01-01T10:00:00+00:00")


def record(plan: SessionPlan, trial: int, response: str | None = None) -> TrialRecord:
    pattern = plan.order[trial - 1]
    return TrialRecord(plan.subject, plan.session, trial, pattern, response or pattern, 812.25, "2026-01-01T10:00:01",
                       "1", plan.pattern(pattern).pattern_id, 1, 1000 * trial)


@pytest.fixture
def paths(tmp_path):
    return session_paths(tmp_path / "data", "S1", "1")


def test_each_trial_is_in_the_file_as_soon_as_it_is_appended(paths):
    plan = make_plan()
    log = SessionLog.create(*paths, plan)
    log.append(record(plan, 1))
    log.append(record(plan, 2, response="CD" if plan.order[1] != "CD" else "EI"))
    rows = list(csv.DictReader(open(paths[0])))  # read while the log is still open
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [(r["trial"], r["pattern"], r["correct"], r["rt_ms"], r["glove_onset_ms"]) for r in rows] == [
        ("1", plan.order[0], "1", "812.2", "1000"), ("2", plan.order[1], "0", "812.2", "2000")]
    log.close()


def test_resume_continues_after_the_last_trial_with_the_same_plan(paths):
    plan = make_plan()
    log = SessionLog.create(*paths, plan)
    for n in (1, 2, 3):
        log.append(record(plan, n))
    log.close()
    resumed = SessionLog.resume(*paths)
    assert resumed.plan == plan and resumed.next_trial == 4 and resumed.notes == []
    assert [r.trial for r in resumed.completed] == [1, 2, 3]
    for n in (4, 5, 6):
        resumed.append(record(plan, n))
    assert resumed.done
    resumed.close()
    assert [int(r["trial"]) for r in csv.DictReader(open(paths[0]))] == [1, 2, 3, 4, 5, 6]


def test_an_incomplete_last_line_is_removed_and_its_trial_run_again(paths):
    plan = make_plan()
    log = SessionLog.create(*paths, plan)
    log.append(record(plan, 1))
    log.close()
    with open(paths[0], "a") as f:
        f.write(f"S1,1,2,{plan.order[1]},E")  # killed in the middle of writing trial 2
    resumed = SessionLog.resume(*paths)
    assert resumed.next_trial == 2 and "removed an incomplete last line" in resumed.notes[0]
    resumed.append(record(plan, 2))
    resumed.close()
    assert [int(r["trial"]) for r in csv.DictReader(open(paths[0]))] == [1, 2]


def test_an_existing_session_is_never_overwritten(paths):
    plan = make_plan()
    SessionLog.create(*paths, plan).close()
    before = paths[1].read_text()
    with pytest.raises(SessionError, match="exists: continue that session with --resume"):
        SessionLog.create(*paths, make_plan())
    assert paths[1].read_text() == before


def test_trials_out_of_plan_are_refused(paths):
    plan = make_plan()
    log = SessionLog.create(*paths, plan)
    with pytest.raises(SessionError, match="does not follow the plan"):
        log.append(record(plan, 2))
    log.close()


def test_an_edited_csv_is_not_resumed(paths):
    plan = make_plan()
    log = SessionLog.create(*paths, plan)
    log.append(record(plan, 1))
    log.close()
    text = paths[0].read_text().replace(f",1,{plan.order[0]},", ",1,XX,", 1)
    paths[0].write_text(text)
    with pytest.raises(SessionError, match="line 2 has trial 1 \\(XX\\).*the file was edited"):
        SessionLog.resume(*paths)


def test_resume_without_a_session_says_so(paths):
    with pytest.raises(SessionError, match="nothing to resume"):
        SessionLog.resume(*paths)


def test_a_damaged_plan_is_reported(paths):
    SessionLog.create(*paths, make_plan()).close()
    raw = json.loads(paths[1].read_text())
    del raw["order"]
    paths[1].write_text(json.dumps(raw))
    with pytest.raises(SessionError, match="not a readable session plan"):
        SessionLog.resume(*paths)


@pytest.mark.parametrize("subject", ["", "S 1", "../S1", "a/b", "-x"])
def test_ids_that_cannot_name_a_file_are_refused(tmp_path, subject):
    with pytest.raises(SessionError, match="use 1-64 letters, digits"):
        session_paths(tmp_path, subject, "1")


def test_unconfirmed_plays_are_kept_and_a_session_of_the_earlier_columns_goes_on_in_them(paths):
    plan = make_plan()
    log = SessionLog.create(*paths, plan)
    log.append(replace(record(plan, 1), presentations=1, unconfirmed_plays=2))
    log.close()
    resumed = SessionLog.resume(*paths)
    assert resumed.completed[0].unconfirmed_plays == 2 and resumed.notes == []
    resumed.close()
    # A session started by a version without the column: read as it is, continued in its columns.
    rows = paths[0].read_text().splitlines()
    v1 = [",".join(CSV_COLUMNS_V1)] + [line.rsplit(",", 1)[0] for line in rows[1:]]
    paths[0].write_text("\n".join(v1) + "\n")
    resumed = SessionLog.resume(*paths)
    assert resumed.completed[0].unconfirmed_plays == 0
    assert any("without the unconfirmed_plays column" in note for note in resumed.notes)
    resumed.append(record(plan, 2))
    resumed.close()
    lines = paths[0].read_text().splitlines()
    assert all(line.count(",") == len(CSV_COLUMNS_V1) - 1 for line in lines), lines
    again = SessionLog.resume(*paths)
    assert [r.trial for r in again.completed] == [1, 2]
    again.close()
