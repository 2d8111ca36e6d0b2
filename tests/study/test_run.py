"""``study run`` as a participant uses it: a real process on a pty, keys typed as the prompts
appear, the real GloveLink on the glove emulator (its firmware core), and what the emulator's
motors did compared with what the CSV says was played.

Patterns are short custom ones (uploaded through the link, as a lab's redesigned patterns
would be) so a session takes seconds; one test plays built-ins through the XBee emulators.
"""

from __future__ import annotations

import csv
import json
import signal
from pathlib import Path

import pytest

from swarmtouch import cli, protocol
from swarmtouch.study.design import trial_order
from swarmtouch.study.patterns import study_patterns
from swarmtouch_sim.glove import GloveEmulator
from swarmtouch_sim.glove.line_proxy import SerialLineProxy

from tests.study.glove_record import presentations, read_motor_log
from tests.study.pty_driver import PtyCommand

NAMES = ("rise", "fall", "flat")
KEY_OF = {"rise": "1", "fall": "2", "flat": "3"}
PROMPT = r"trial (\d+)/(\d+): which pattern\? "


@pytest.fixture
def glove(emulator_path):
    with GloveEmulator(clock="real", binary=emulator_path) as emulator:
        yield emulator


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def answer_trials(command: PtyCommand, answer, count: int | None = None) -> list[int]:
    """Answer each prompt with ``answer(trial_number)``, ``count`` times or until the session ends."""
    answered = []
    while count is None or len(answered) < count:
        match = command.expect(PROMPT + "|done\\.")
        if match.group(0) == "done.":
            break
        number = int(match.group(1))
        command.type(answer(number))
        answered.append(number)
    return answered


def start_session(commands, port: str, pattern_file: Path, subject: str, names, seed: int, repeats: int = 2):
    """A session of the short patterns ``names`` on ``port``, past its start; returns it, its order and its keys."""
    run = commands("study", "run", "--subject", subject, "--data-dir", "data", "--port", port,
                   "--pattern-file", str(pattern_file), "--patterns", ",".join(names), "--repeats", str(repeats),
                   "--seed", str(seed), "--no-training", "--iti-ms", "100")
    run.expect("Press Enter to start")
    run.type("\n")
    return run, trial_order(names, repeats, seed), {name: str(k) for k, name in enumerate(names, start=1)}


def wrong_every_third(order):
    """The key of the right pattern, except every third trial gets the next pattern's key."""

    def answer(number: int) -> str:
        played = order[number - 1]
        if number % 3 == 0:
            played = NAMES[(NAMES.index(played) + 1) % len(NAMES)]
        return KEY_OF[played]

    return answer


def test_sim_session_records_exactly_what_the_emulator_played(commands, pattern_file, short_patterns, tmp_path, capsys):
    motor_log = tmp_path / "motors.csv"
    run = commands("study", "run", "--subject", "S01", "--sim", "--pattern-file", str(pattern_file), "--repeats", "3",
                   "--seed", "11", "--iti-ms", "150", "--data-dir", "data", "--sim-motor-log", str(motor_log))
    run.expect("end training")
    # Flat, cut by "a" (rise first): rise's first motors are never flat's, so its onset shows in the
    # motor log whenever the key lands. (Fall cut in its second step by rise, whose first step is
    # that same finger at that level, changes no motor: under load that read as fall, fall.)
    run.type("3")
    run.expect(r"feeling flat \(custom slot 2\)")
    run.type("a")
    for name in NAMES:
        run.expect(f"feeling {name}")
    run.type("\n")
    run.expect(r"Answer keys:  1 rise   2 fall   3 flat      p pause   q quit")
    run.expect("Press Enter to start")
    run.type("\n")
    order = trial_order(NAMES, 3, seed=11)
    assert answer_trials(run, wrong_every_third(order)) == list(range(1, 10))
    assert run.wait() == 0, run.stderr()
    assert "all 9 trials recorded in data/S01_1.csv (6 correct)" in run.screen

    rows = read_csv(tmp_path / "data" / "S01_1.csv")
    assert [r["trial"] for r in rows] == [str(n) for n in range(1, 10)]
    assert tuple(r["pattern"] for r in rows) == order
    assert [r["response"] for r in rows] == [NAMES["123".index(wrong_every_third(order)(n))] for n in range(1, 10)]
    assert [r["correct"] for r in rows] == ["0" if n % 3 == 0 else "1" for n in range(1, 10)]
    assert all(float(r["rt_ms"]) >= 0 and r["presentations"] == "1" for r in rows)

    played = presentations(read_motor_log(motor_log), short_patterns)
    assert [p.name for p in played] == ["flat", *NAMES, *order]  # training (keys cut it short), then the trials
    trials = played[4:]
    assert all(p.complete for p in trials)
    assert [int(r["glove_onset_ms"]) for r in rows] == [p.start_ms for p in trials]  # each row is its own play

    assert cli.main(["study", "analyze", str(tmp_path / "data"), "--json"]) == 0
    results = json.loads(capsys.readouterr().out)
    assert results["trials"] == 9 and results["subjects"][0]["correct"] == 6
    assert results["patterns"] == list(NAMES) and sum(map(sum, results["confusion"]["counts"])) == 9


def test_builtin_patterns_through_the_xbee_emulators(commands, tmp_path):
    motor_log = tmp_path / "motors.csv"
    run = commands("study", "run", "--subject", "S02", "--sim", "--xbee", "--api-mode", "1", "--patterns", "EI,CD",
                   "--keys", "fj", "--repeats", "1", "--seed", "3", "--no-training", "--iti-ms", "100", "--feedback",
                   "--data-dir", "data", "--sim-motor-log", str(motor_log))
    run.expect("behind emulated XBee modules")
    run.expect(r"Answer keys:  f EI   j CD ")
    run.type("\n")
    answer_trials(run, lambda number: "f")
    assert run.wait(timeout_s=60) == 0, run.stderr()
    rows = read_csv(tmp_path / "data" / "S02_1.csv")
    order = trial_order(["EI", "CD"], 1, seed=3)
    assert tuple(r["pattern"] for r in rows) == order and [r["response"] for r in rows] == ["EI", "EI"]
    assert "which pattern? EI   right" in run.screen and "which pattern? EI   it was CD" in run.screen
    assert [r["pattern_id"] for r in rows] == [{"EI": "5", "CD": "1"}[name] for name in order]
    played = presentations(read_motor_log(motor_log), study_patterns(["EI", "CD"]))
    assert [(p.name, p.complete) for p in played] == [(name, True) for name in order]


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_killed_session_resumes_with_the_same_order_and_no_trial_lost_or_repeated(commands, glove, pattern_file,
                                                                                 short_patterns, tmp_path, signum):
    first, order, _ = start_session(commands, glove.port, pattern_file, "S03", NAMES, seed=5, repeats=3)
    answer_trials(first, lambda n: KEY_OF[order[n - 1]], count=4)
    first.expect(PROMPT)  # trial 5 is playing, unanswered
    first.kill(signum)
    code = first.wait()
    if signum == signal.SIGINT:
        assert code == 130
        assert "stopped (interrupted) with 4 of 9 trials recorded" in first.stderr()
        assert "--resume" in first.stderr()
    else:
        assert code == -signal.SIGKILL
    assert len(read_csv(tmp_path / "data" / "S03_1.csv")) == 4

    second = commands("study", "run", "--subject", "S03", "--data-dir", "data", "--port", glove.port, "--resume")
    second.expect("resuming at trial 5")
    second.expect("Press Enter to start")  # no training on resume
    assert "Training" not in second.screen
    second.type("\n")
    assert answer_trials(second, lambda n: KEY_OF[order[n - 1]]) == [5, 6, 7, 8, 9]
    assert second.wait() == 0, second.stderr()

    rows = read_csv(tmp_path / "data" / "S03_1.csv")
    assert [int(r["trial"]) for r in rows] == list(range(1, 10))
    assert tuple(r["pattern"] for r in rows) == order and all(r["correct"] == "1" for r in rows)
    played = presentations(glove.motor_events(), short_patterns)
    assert [p.name for p in played] == [*order[:5], *order[4:]]  # trial 5 felt before the kill, and again
    assert [int(r["glove_onset_ms"]) for r in rows] == [p.start_ms for p in played[:4] + played[5:]]


def test_pause_plays_the_unanswered_trial_again(commands, glove, pattern_file, short_patterns, tmp_path):
    run, order, key_of = start_session(commands, glove.port, pattern_file, "S04", ["rise", "flat"], seed=1)
    answer_trials(run, lambda n: key_of[order[n - 1]], count=1)
    run.expect(r"trial 2/4: which pattern\? ")
    run.type("p")
    run.expect("paused: this trial is played again when you go on")
    run.type("x")
    answer_trials(run, lambda n: key_of[order[n - 1]])
    assert run.wait() == 0, run.stderr()
    rows = read_csv(tmp_path / "data" / "S04_1.csv")
    assert [r["presentations"] for r in rows] == ["1", "2", "1", "1"]
    played = presentations(glove.motor_events(), [p for p in short_patterns if p.name in ("rise", "flat")])
    assert [p.name for p in played] == [order[0], order[1], order[1], order[2], order[3]]


def test_q_stops_and_says_how_to_resume(commands, glove, pattern_file, tmp_path):
    run, _, _ = start_session(commands, glove.port, pattern_file, "S05", NAMES, seed=2)
    run.expect(PROMPT)
    run.type("q")
    assert run.wait() == 1
    assert "stopped (stopped with q) with 0 of 6 trials recorded" in run.stderr()
    assert read_csv(tmp_path / "data" / "S05_1.csv") == []
    again = commands("study", "run", "--subject", "S05", "--data-dir", "data", "--port", glove.port,
                     "--pattern-file", str(pattern_file))
    assert again.wait() == 2
    assert "S05_1.plan.json exists: continue that session with --resume" in again.stderr() \
        or "S05_1.csv exists: continue that session with --resume" in again.stderr()


def test_lost_glove_link_pauses_the_session_until_the_glove_is_back(commands, glove, pattern_file, short_patterns,
                                                                    tmp_path):
    with SerialLineProxy(glove.port) as line:
        run, order, key_of = start_session(commands, line.port, pattern_file, "S06", ["fall", "flat"], seed=4)
        answer_trials(run, lambda n: key_of[order[n - 1]], count=1)
        run.expect(r"trial 2/4: which pattern\? ")
        line.cut()
        run.expect("The glove link is lost", timeout_s=15)
        line.restore()
        run.expect("The glove is back", timeout_s=15)
        run.type(" ")
        assert answer_trials(run, lambda n: key_of[order[n - 1]]) == [2, 3, 4]
        assert run.wait() == 0, run.stderr()
    rows = read_csv(tmp_path / "data" / "S06_1.csv")
    assert tuple(r["pattern"] for r in rows) == order
    assert [r["presentations"] for r in rows] == ["1", "2", "1", "1"]


class _LoseRepliesToPlay:
    """Line rewrites that lose every reply (Ack, Nack, events) to the ``nth`` Play frame the host
    sends, its resends included (same sequence number), until the next Play: the glove plays it,
    the host never hears so."""

    def __init__(self, nth: int, events: bool = True) -> None:
        self.nth, self.events, self.plays, self.lost = nth, events, 0, 0
        self._losing = False

    def to_glove(self, encoded: bytes) -> bytes:
        frame = protocol.decode_frame(encoded)
        if isinstance(frame.message, protocol.Play) and frame.seq != getattr(self, "_seq", None):
            self.plays += 1
            self._seq, self._losing = frame.seq, self.plays == self.nth
        return encoded

    def to_host(self, encoded: bytes) -> bytes | None:
        message = protocol.decode_frame(encoded).message
        replies = (self.events and isinstance(message, protocol.Event)) or (
            isinstance(message, (protocol.Ack, protocol.Nack)) and message.msg_id == protocol.Play.MSG_ID)
        if self._losing and replies:
            self.lost += 1
            return None
        return encoded


@pytest.mark.parametrize("events_lost", [True, False], ids=["every-reply-lost", "only-acks-lost"])
def test_a_play_whose_replies_are_lost_is_counted_once_never_dropped(commands, glove, pattern_file, short_patterns,
                                                                     tmp_path, events_lost):
    # Trial 2's first Play reaches the glove, which plays it, but its Ack (and the link's resends'
    # Acks) are lost. With its events lost too the runner cannot know it was felt: it says so,
    # plays the trial again once a key is pressed, and the CSV counts that Play apart, as
    # unconfirmed. With its STARTED event come, it was played: one more presentation.
    lose = _LoseRepliesToPlay(nth=2, events=events_lost)
    with SerialLineProxy(glove.port, to_glove=lose.to_glove, to_host=lose.to_host) as line:
        run, order, key_of = start_session(commands, line.port, pattern_file, "S07", ["rise", "flat"], seed=3)
        answer_trials(run, lambda n: key_of[order[n - 1]], count=1)
        screen = run.expect(r"the glove (did not|played) \w+.*Press any key to go on", timeout_s=15).group(0)
        run.type(" ")
        assert answer_trials(run, lambda n: key_of[order[n - 1]]) == [2, 3, 4]
        assert run.wait() == 0, run.stderr()
    assert lose.lost >= 2  # the Ack of the Play and of the link's resends at least
    rows = read_csv(tmp_path / "data" / "S07_1.csv")
    assert tuple(r["pattern"] for r in rows) == order
    # What the participant felt: trial 2 twice; the CSV counts both, one of them as unconfirmed.
    played = presentations(glove.motor_events(), [p for p in short_patterns if p.name in ("rise", "flat")])
    assert [p.name for p in played] == [order[0], order[1], order[1], order[2], order[3]]
    assert [int(r["presentations"]) + int(r.get("unconfirmed_plays", 0)) for r in rows] == [1, 2, 1, 1]
    trial_2 = ("1", "1") if events_lost else ("2", "0")
    assert [(r["presentations"], r["unconfirmed_plays"]) for r in rows] == [("1", "0"), trial_2, ("1", "0"),
                                                                           ("1", "0")]
    assert ("it may have been felt, and is recorded as unconfirmed" if events_lost else
            "but its reply was lost") in screen, screen
    # The onset of trial 2 is that of its confirmed play (the second), not the lost one's.
    assert int(rows[1]["glove_onset_ms"]) == played[2].start_ms


def test_bad_options_are_refused_before_anything_is_written(commands, pattern_file, tmp_path):
    unknown = commands("study", "run", "--subject", "S07", "--sim", "--patterns", "CD,XX", "--data-dir", "data")
    assert unknown.wait() == 2 and "unknown pattern 'XX'" in unknown.stderr()
    clash = commands("study", "run", "--subject", "S07", "--sim", "--port", "/dev/ttyACM0", "--data-dir", "data")
    assert clash.wait() == 2 and "--sim runs on the glove emulator: drop --port" in clash.stderr()
    nowhere = commands("study", "run", "--subject", "S07", "--data-dir", "data")
    assert nowhere.wait() == 2 and "say where the glove is" in nowhere.stderr()
    missing = commands("study", "run", "--subject", "S07", "--resume", "--sim", "--data-dir", "data")
    assert missing.wait() == 2 and "nothing to resume" in missing.stderr()
    assert not (tmp_path / "data").exists()


def test_resume_refuses_options_that_contradict_the_plan_and_a_finished_session_is_left_alone(tmp_path, capsys):
    from swarmtouch.study.session import SessionLog, SessionPlan, session_paths

    patterns = study_patterns(["CD", "EI"])
    plan = SessionPlan("S08", "1", 3, 1, "shuffled", trial_order(["CD", "EI"], 1, 3), patterns, "2026-01-01T00:00:00")
    log = SessionLog.create(*session_paths(tmp_path, "S08", "1"), plan)
    base = ["study", "run", "--subject", "S08", "--data-dir", str(tmp_path), "--resume", "--sim"]
    assert cli.main([*base, "--repeats", "10"]) == 2
    assert "--repeats 10: this session was planned with 1" in capsys.readouterr().err
    assert cli.main([*base, "--patterns", "CD,EC"]) == 2
    assert "this session was planned with CD,EI" in capsys.readouterr().err
    from swarmtouch.study.session import TrialRecord

    for n, name in enumerate(plan.order, start=1):
        log.append(TrialRecord("S08", "1", n, name, name, 500.0, "t", "1", plan.pattern(name).pattern_id))
    log.close()
    assert cli.main(base) == 0
    assert "all 2 trials are recorded already; nothing to resume" in capsys.readouterr().out
