"""``study analyze`` refuses corrupt data instead of averaging it: truncated lines, pattern names
outside the plan or the spec, files that are not UTF-8; header-only files are named in the notes;
an output directory it cannot write is refused before anything is written."""

from __future__ import annotations

import json

import pytest

from swarmtouch import cli
from swarmtouch.study.analysis import analyze
from swarmtouch.study.design import trial_order
from swarmtouch.study.patterns import study_patterns
from swarmtouch.study.session import CSV_COLUMNS, SessionLog, SessionPlan, TrialRecord, session_paths
from swarmtouch.study.trials import StudyDataError, load_trials

PATTERNS = ["CD", "EI", "EC"]


def write_session(directory, subject="S1", trials=6, wrong=()):
    """A real session written by SessionLog (plan + CSV); ``wrong`` trial numbers get a wrong answer."""
    patterns = study_patterns(PATTERNS)
    order = trial_order(PATTERNS, 2, seed=3)
    plan = SessionPlan(subject, "1", 3, 2, "shuffled", order, patterns, "2026-01-01T10:00:00+00:00")
    csv_path, plan_path = session_paths(directory, subject, "1")
    log = SessionLog.create(csv_path, plan_path, plan)
    for n in range(1, trials + 1):
        pattern = order[n - 1]
        response = next(p for p in PATTERNS if p != pattern) if n in wrong else pattern
        log.append(TrialRecord(subject, "1", n, pattern, response, 900.0, "2026-01-01T10:00:01", "1",
                               plan.pattern(pattern).pattern_id, 1, None))
    log.close()
    return csv_path


def analyze_cli(capsys, *args):
    code = cli.main(["study", "analyze", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def test_a_line_truncated_by_a_crash_is_refused_with_file_and_line(tmp_path, capsys):
    path = write_session(tmp_path, trials=5)
    # The process died while writing trial 6: "...,900.0,..." was cut after "9".
    with open(path, "a", encoding="utf-8") as f:
        f.write("S1,1,6,EC,EC,1,9")
    with pytest.raises(StudyDataError, match=rf"^{path}:7: 7 cells where the header has {len(CSV_COLUMNS)}: an incomplete line"):
        load_trials([path])
    code, out, err = analyze_cli(capsys, path)
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and f"{path}:7" in err and "--resume" in err and "Traceback" not in err


def test_a_session_file_whose_last_line_lost_its_newline_is_refused(tmp_path):
    path = write_session(tmp_path, trials=6)
    data = path.read_bytes()
    path.write_bytes(data[:-1])  # every cell is there, but the line was never finished
    with pytest.raises(StudyDataError, match=rf"^{path}:7: .*an incomplete line"):
        load_trials([path])


def test_a_short_row_in_the_middle_of_a_typed_file_is_refused(tmp_path):
    path = tmp_path / "typed.csv"
    path.write_text("subject,session,trial,pattern,response,correct,rt_ms\nS1,1,1,CD,CD,1,900\nS1,1,2,EI,EI,1\n"
                    "S1,1,3,EC,EC,1,900\n")
    with pytest.raises(StudyDataError, match=rf"^{path}:3: 6 cells where the header has 7"):
        load_trials([path])
    path.write_text("subject,session,trial,pattern,response,correct,rt_ms\nS1,1,1,CD,CD,1,900,extra\n")
    with pytest.raises(StudyDataError, match=rf"^{path}:2: 8 cells where the header has 7"):
        load_trials([path])


def test_a_pattern_not_in_the_sessions_plan_is_refused(tmp_path, capsys):
    path = write_session(tmp_path, trials=6)
    lines = path.read_text().splitlines(keepends=True)
    lines[3] = lines[3].replace(f",{lines[3].split(',')[3]},{lines[3].split(',')[3]},", ",CC,CC,", 1)
    path.write_text("".join(lines))
    with pytest.raises(StudyDataError, match=rf"^{path}:4: pattern 'CC' is not one of the patterns of its plan "
                                             r"S1_1\.plan\.json \(CD, EC, EI\)"):
        load_trials([path])
    code, _, err = analyze_cli(capsys, tmp_path)
    assert code == 1 and "pattern 'CC'" in err and "Traceback" not in err


@pytest.mark.parametrize("column, row", [
    ("pattern", "S1,1,2,XX,XX,1,900\n"),
    ("response", "S1,1,2,CD,EIX,0,900\n"),
])
def test_a_name_outside_the_spec_is_refused_when_there_is_no_plan(tmp_path, column, row):
    path = tmp_path / "typed.csv"
    path.write_text("subject,session,trial,pattern,response,correct,rt_ms\nS1,1,1,CC,CC,1,900\n" + row)
    with pytest.raises(StudyDataError, match=rf"^{path}:3: {column} '\w+' is not one of the spec's built-in "
                                             r"patterns \(no \.plan\.json next to the file\)"):
        load_trials([path])


def test_a_header_only_session_file_is_named_in_the_notes(tmp_path, capsys):
    for subject in ("S1", "S2"):
        write_session(tmp_path, subject, wrong=(2,) if subject == "S1" else (3, 4))
    empty = write_session(tmp_path, "S3", trials=0)
    assert empty.read_text() == ",".join(CSV_COLUMNS) + "\n"
    notes: list[str] = []
    trials = load_trials([tmp_path], notes)
    assert notes == [f"{empty}: no trials, only the header (a session stopped before its first answer); left out"]
    assert notes[0] in analyze(trials, notes=notes).notes
    code, out, err = analyze_cli(capsys, tmp_path, "--json")
    assert code == 0
    assert notes[0] in json.loads(out)["notes"] and f"note: {notes[0]}" in err


def test_a_utf8_bom_is_accepted(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbfsubject,session,trial,pattern,response,correct,rt_ms\r\nS1,1,1,CD,CD,1,900\r\n")
    [trial] = load_trials([path])
    assert (trial.subject, trial.pattern, trial.rt_ms) == ("S1", "CD", 900.0)


def test_a_file_that_is_not_utf8_is_named(tmp_path, capsys):
    path = tmp_path / "latin1.csv"
    path.write_bytes("subject,session,trial,pattern,response,correct,rt_ms\nJosé,1,1,CD,CD,1,900\n".encode("latin-1"))
    code, out, err = analyze_cli(capsys, path)
    assert code == 1 and out == ""
    assert err == f"swarmtouch study analyze: {path}: not UTF-8 text (byte 0xe9 at offset 56); save it as UTF-8 CSV\n"


@pytest.mark.parametrize("out_dir", ["/proc/swarmtouch-report", "{tmp}/a-file/report"])
def test_an_output_directory_that_cannot_be_written_is_refused_before_writing(tmp_path, capsys, out_dir):
    data = tmp_path / "data"
    write_session(data, "S1", wrong=(1,))
    write_session(data, "S2", wrong=(2, 5))
    (tmp_path / "a-file").write_text("x")
    before = sorted(tmp_path.rglob("*"))
    code, out, err = analyze_cli(capsys, data, "--out", out_dir.format(tmp=tmp_path))
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and err.startswith("swarmtouch study analyze: --out: ") and "Traceback" not in err
    assert sorted(tmp_path.rglob("*")) == before


def test_resuming_a_session_file_that_is_not_utf8_is_refused_and_left_as_it_is(tmp_path):
    from swarmtouch.study.session import SessionError

    path = write_session(tmp_path, trials=3)
    damaged = path.read_bytes().replace(b"S1,1,2,", b"S\xe91,1,2,")
    path.write_bytes(damaged)
    with pytest.raises(SessionError, match=rf"^{path}: not UTF-8 text \(byte \d+\); it was edited or damaged"):
        SessionLog.resume(path, path.with_name("S1_1.plan.json"))
    assert path.read_bytes() == damaged


@pytest.mark.parametrize("alpha", ["5", "nan", "0"])
def test_a_significance_level_outside_0_1_is_a_usage_error(tmp_path, capsys, alpha):
    path = write_session(tmp_path, trials=3)
    code, out, err = analyze_cli(capsys, path, "--alpha", alpha)
    assert code == 2 and out == ""
    assert err.startswith("swarmtouch study analyze: --alpha: must be ") and err.count("\n") == 1
