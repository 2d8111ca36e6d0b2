"""The interactive part of a session: training, then one trial after another.

A trial: wait the inter-trial interval, drop any type-ahead, play the pattern, take the first
answer key (its time from the onset is the response time), append the trial to the CSV at once,
then let the pattern play to its end, so that every stimulus is felt whole. ``p`` pauses (a
trial not yet answered is played again after the pause), ``q`` or Ctrl-C stops the session so
that ``--resume`` continues it, and a lost glove link pauses the session until the glove is back.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace
from datetime import datetime
from typing import Callable, TextIO

from swarmtouch.paramsets import check_ranges, ranged
from swarmtouch.study.keys import EndOfInput, KeyInput, KeyPress
from swarmtouch.study.patterns import StudyPattern
from swarmtouch.study.session import SessionLog, TrialRecord
from swarmtouch.study.sitting import TrainingLog
from swarmtouch.study.stimulus import GloveStimulus, LinkDown, Onset, StimulusError

PAUSE_KEY = "p"
QUIT_KEY = "q"
PLAY_ALL_KEY = "a"
START_KEYS = ("\n", "\r", " ")


class StudyStopped(Exception):
    """The session was stopped before its end (q, Ctrl-C, end of input); it can be resumed."""


@dataclass(frozen=True)
class RunOptions:
    """How trials are paced.

    Attributes
    ----------
    iti_ms : int
        From the end of one pattern to the onset of the next [ms].
    feedback : bool
        Tell the participant the right answer after each trial.
    end_margin_s : float
        A pattern whose end event does not come is taken as ended this long after its
        nominal duration [s].
    poll_s : float
        How often the loop looks at the glove and the stop request while waiting for a key [s].
    """

    iti_ms: int = ranged(1500, ge=0)
    feedback: bool = False
    end_margin_s: float = ranged(2.0, gt=0)
    poll_s: float = ranged(0.05, gt=0)

    def __post_init__(self) -> None:
        check_ranges(self)  # "iti_ms: must be >= 0, got -1", the one format


@dataclass
class _Plays:
    """The Plays of one trial so far: ``started`` by the glove (it said so), ``unconfirmed``
    (sent and not refused, but every reply lost)."""

    started: int = 0
    unconfirmed: int = 0

    def count_failed(self, exc: StimulusError) -> None:
        if exc.started:
            self.started += 1
        elif exc.sent:
            self.unconfirmed += 1


def progress_bar(done: int, total: int, width: int = 24) -> str:
    """``[#########---------------]  9/24`` (``done`` of ``total`` trials recorded)."""
    filled = 0 if total <= 0 else min(width, round(width * done / total))
    return f"[{'#' * filled}{'-' * (width - filled)}] {done:>{len(str(total))}}/{total}"


class StudyRunner:
    """Runs a session's training and trials on the glove, answers from the keyboard.

    Parameters
    ----------
    stimulus : GloveStimulus
        Connected.
    log : SessionLog
        Where trials go; trials already in it are not run again.
    keys : KeyInput
        Entered (the terminal in cbreak mode).
    out : TextIO
        The participant's screen.
    options : RunOptions
    stop_requested : threading.Event
        Set (by a signal handler) to stop at the next safe point.
    now : callable
        Wall-clock time of an answer, for the CSV's timestamp.
    training_log : TrainingLog, optional
        Gets every pattern felt in training.
    """

    def __init__(self, stimulus: GloveStimulus, log: SessionLog, keys: KeyInput, out: TextIO,
                 options: RunOptions = RunOptions(), stop_requested: threading.Event | None = None,
                 now: Callable[[], datetime] = lambda: datetime.now().astimezone(),
                 training_log: TrainingLog | None = None) -> None:
        self._stimulus = stimulus
        self._training_log = training_log
        self._label = "trial"
        self._log = log
        self._keys = keys
        self._out = out
        self._options = options
        self._stop = stop_requested or threading.Event()
        self._now = now
        self._patterns = log.plan.patterns
        self._by_key = {p.key: p for p in self._patterns}
        self._held: KeyPress | None = None

    # ------------------------------------------------------------------ screen

    def _say(self, text: str = "", end: str = "\n") -> None:
        self._out.write(text + end)
        self._out.flush()

    def legend(self) -> str:
        """The answer keys, as shown on screen."""
        answers = "   ".join(f"{p.key} {p.name}" for p in self._patterns)
        return f"{answers}      {PAUSE_KEY} pause   {QUIT_KEY} quit"

    # ------------------------------------------------------------------ training

    def train(self) -> None:
        """Let the participant feel each pattern with its name, as often as they like.

        A key pressed while a pattern plays cuts it short and takes effect at once.

        Raises
        ------
        StudyStopped
            On q, Ctrl-C or end of input.
        """
        play_all = PLAY_ALL_KEY not in self._by_key
        self._say("Training: press a pattern's key to feel it; its name is shown. Press it again to repeat.")
        for p in self._patterns:
            self._say(f"  {p.key}  {p.name:<12} {p.description}")
        self._say(("  a  every pattern in turn      " if play_all else "  ")
                  + f"Enter  end training      {QUIT_KEY}  quit")
        while True:
            press = self._next_key()
            if press.key in START_KEYS:
                self._stimulus.stop()
                return
            if press.key == QUIT_KEY:
                self._stimulus.stop()
                raise StudyStopped("stopped with q during training")
            if press.key == PLAY_ALL_KEY and play_all:
                for pattern in self._patterns:
                    if not self._train_on(pattern, "all") or not self._idle(self._options.iti_ms / 1000.0,
                                                                            until_key=True):
                        break
                continue
            pattern = self._by_key.get(press.key)
            if pattern is not None:
                self._train_on(pattern, "key")

    def _train_on(self, pattern: StudyPattern, via: str) -> bool:
        """Play one training pattern to its end; False if a key (left to be read) cut it short."""
        onset = self._present(pattern)
        self._say(f"  feeling {pattern.name} ({pattern.description})")
        whole = False
        try:
            deadline = time.monotonic() + pattern.duration_ms / 1000.0 + self._options.end_margin_s
            while not self._stimulus.ended(onset, pattern) and time.monotonic() < deadline:
                self._check_stop()
                if self._stimulus.link_down is not None:
                    self._wait_for_link()
                    return False
                if self._key_waiting(self._options.poll_s):
                    return False
            whole = True
            return True
        finally:
            if self._training_log is not None:  # a whole play was felt whole; a cut one until the key
                cut_ms = (time.monotonic() - onset.t_s) * 1000.0
                felt_ms = float(pattern.duration_ms) if whole else min(cut_ms, float(pattern.duration_ms))
                self._training_log.felt(pattern.name, felt_ms, whole, via)

    # ------------------------------------------------------------------ practice

    def run_practice(self, practice: SessionLog) -> None:
        """The scored practice block: its trials go to ``practice`` (their own CSV), with the answer shown.

        Raises
        ------
        StudyStopped
            As :meth:`run_trials`; answered practice trials are saved and a resume continues them.
        """
        main, feedback = self._log, self._options.feedback
        self._log, self._label = practice, "practice"
        self._options = replace(self._options, feedback=True)
        try:
            self._say(f"Practice: {len(practice.plan.order)} trials with the right answer shown after each; "
                      "they are saved apart and not analysed.")
            self.run_trials(end=f"end of practice ({len(practice.plan.order)} trials).")
        finally:
            self._log, self._label = main, "trial"
            self._options = replace(self._options, feedback=feedback)

    # ------------------------------------------------------------------ trials

    def run_trials(self, end: str = "done.") -> None:
        """Run every trial not yet in the log; ``end`` is shown after the last one.

        Raises
        ------
        StudyStopped
            On q, Ctrl-C or end of input; every answered trial is in the CSV.
        """
        total = len(self._log.plan.order)
        self._say(f"Answer keys:  {self.legend()}")
        if self._log.done:
            return
        self._say("Press Enter to start.", end="")
        while (key := self._next_key().key) not in START_KEYS:
            if key == QUIT_KEY:
                self._say()
                raise StudyStopped("stopped with q before the first trial")
        self._say()
        while not self._log.done:
            number = self._log.next_trial
            pattern = self._log.plan.pattern(self._log.plan.order[number - 1])
            self._run_trial(number, total, pattern)
        self._say(f"{progress_bar(total, total)}  {end}")

    def _run_trial(self, number: int, total: int, pattern: StudyPattern) -> None:
        plays = _Plays()
        try:
            self._play_trial(number, total, pattern, plays)
        except StudyStopped:
            if plays.unconfirmed:  # not in the CSV (unanswered), so said here: --resume plays it afresh
                self._say(f"{self._label} {number} was not answered: {plays.started} play(s) confirmed, "
                          f"{plays.unconfirmed} sent without any reply (they may have been felt).")
            raise

    def _play_trial(self, number: int, total: int, pattern: StudyPattern, plays: "_Plays") -> None:
        while True:
            self._idle(self._options.iti_ms / 1000.0)
            self._discard_keys()
            onset = self._present(pattern, plays)
            self._discard_keys()  # a key typed before the onset must not answer it
            self._say(f"{progress_bar(number - 1, total)}  {self._label} {number}/{total}: which pattern? ", end="")
            answer = self._answer(onset, pattern)
            if answer is None:
                continue  # paused or the link was lost: the trial is played again
            press, response = answer
            record = TrialRecord(self._log.plan.subject, self._log.plan.session, number, pattern.name, response.name,
                                 rt_ms=(press.t_s - onset.t_s) * 1000.0,
                                 timestamp=self._now().isoformat(timespec="milliseconds"), key=press.key,
                                 pattern_id=pattern.pattern_id, presentations=plays.started,
                                 glove_onset_ms=self._stimulus.started_ms(onset, pattern, timeout_s=0.5),
                                 unconfirmed_plays=plays.unconfirmed)
            self._log.append(record)
            feedback = ""
            if self._options.feedback:
                feedback = "   right" if record.correct else f"   it was {pattern.name}"
            self._say(f"{response.name}{feedback}")
            self._wait_end(onset, pattern)
            return

    def _answer(self, onset: Onset, pattern: StudyPattern) -> tuple[KeyPress, StudyPattern] | None:
        while True:
            self._check_stop()
            if self._stimulus.link_down is not None:
                self._say()
                self._wait_for_link()
                return None
            press = self._read_key(self._options.poll_s)
            if press is None:
                continue
            if press.key in self._by_key:
                return press, self._by_key[press.key]
            if press.key == PAUSE_KEY:
                self._stimulus.stop()
                self._say()
                self._pause("paused: this trial is played again when you go on.")
                return None
            if press.key == QUIT_KEY:
                self._stimulus.stop()
                self._say()
                raise StudyStopped("stopped with q")

    def _wait_end(self, onset: Onset, pattern: StudyPattern) -> None:
        deadline = time.monotonic() + pattern.duration_ms / 1000.0 + self._options.end_margin_s
        while not self._stimulus.ended(onset, pattern) and time.monotonic() < deadline:
            if self._stimulus.link_down is not None:
                return  # the answer is recorded; the next trial waits for the link
            self._idle(self._options.poll_s)

    # ------------------------------------------------------------------ waiting

    def _idle(self, seconds: float, until_key: bool = False) -> bool:
        """Wait ``seconds`` while honouring p, q, a lost link and a stop request.

        With ``until_key``, a key ends the wait early and is left to be read; returns whether
        the whole time passed.
        """
        deadline = time.monotonic() + seconds
        while True:
            self._check_stop()
            if self._stimulus.link_down is not None:
                self._wait_for_link()
            left = deadline - time.monotonic()
            if left <= 0:
                return True
            if until_key:
                if self._key_waiting(min(left, self._options.poll_s)):
                    return False
                continue
            press = self._read_key(min(left, self._options.poll_s))
            if press is None:
                continue
            if press.key == QUIT_KEY:
                self._stimulus.stop()
                raise StudyStopped("stopped with q")
            if press.key == PAUSE_KEY:
                self._stimulus.stop()
                self._pause("paused.")
                return True

    def _pause(self, message: str) -> None:
        self._say(f"{message} Press any key to go on ({QUIT_KEY} stops; the session can be resumed).")
        if self._next_key().key == QUIT_KEY:
            raise StudyStopped("stopped with q")

    def _wait_for_link(self) -> None:
        self._stimulus.stop()
        self._say(f"The glove link is lost ({self._stimulus.link_down}): waiting for it to come back "
                  f"({QUIT_KEY} stops).")
        while self._stimulus.link_down is not None:
            self._check_stop()
            press = self._read_key(self._options.poll_s)
            if press is not None and press.key == QUIT_KEY:
                raise StudyStopped("stopped with q while the glove link was lost")
        self._pause("The glove is back.")

    def _present(self, pattern: StudyPattern, plays: "_Plays | None" = None) -> Onset:
        """Play ``pattern``; on a lost link or a refusal, pause and try again.

        ``plays`` counts every Play sent: started (acknowledged, or only its STARTED event came),
        or unconfirmed (sent, not refused, no reply at all: the participant may have felt it).
        """
        plays = plays if plays is not None else _Plays()
        while True:
            self._check_stop()
            try:
                onset = self._stimulus.present(pattern)
                plays.started += 1
                return onset
            except StimulusError as exc:
                plays.count_failed(exc)
                if isinstance(exc, LinkDown):
                    self._wait_for_link()
                elif exc.started:
                    self._pause(f"the glove played {pattern.name} but its reply was lost ({exc}); it counts as "
                                "presented, and is played again.")
                elif exc.sent:
                    self._pause(f"the glove did not confirm {pattern.name} ({exc}); it may have been felt, and "
                                "is recorded as unconfirmed.")
                else:
                    self._pause(f"the glove did not play {pattern.name}: {exc}.")

    # ------------------------------------------------------------------ keys

    def _key_waiting(self, timeout_s: float) -> bool:
        """Whether a key has been typed (waiting up to ``timeout_s``); it stays to be read."""
        if self._held is None:
            self._held = self._keys_read(timeout_s)
        return self._held is not None

    def _read_key(self, timeout_s: float) -> KeyPress | None:
        if self._held is not None:
            press, self._held = self._held, None
            return press
        return self._keys_read(timeout_s)

    def _keys_read(self, timeout_s: float) -> KeyPress | None:
        try:
            return self._keys.read(timeout_s)
        except EndOfInput:
            raise StudyStopped("the input was closed") from None

    def _discard_keys(self) -> None:
        self._held = None
        self._keys.discard()

    def _next_key(self) -> KeyPress:
        while True:
            self._check_stop()
            if self._stimulus.link_down is not None:
                self._wait_for_link()
            press = self._read_key(self._options.poll_s)
            if press is not None:
                return press

    def _check_stop(self) -> None:
        if self._stop.is_set():
            raise StudyStopped("interrupted")
