"""A session on disk: its plan (JSON) and its trials (CSV), written so that nothing is lost.

``DIR/SUBJECT_SESSION.plan.json`` holds everything needed to continue: the trial order, the
seed, and each pattern's steps and key (a custom pattern file edited later cannot change what a
resumed session plays). ``DIR/SUBJECT_SESSION.csv`` gets one row per answered trial, appended,
flushed and fsync'ed before the next trial starts: a crash, Ctrl-C or SIGKILL loses at most the
trial that was under way, and :meth:`SessionLog.resume` continues with exactly that trial.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarmtouch.study.patterns import StudyPattern

PLAN_FORMAT = 1
CSV_COLUMNS = ("subject", "session", "trial", "pattern", "response", "correct", "rt_ms", "timestamp",
               "key", "pattern_id", "presentations", "glove_onset_ms", "unconfirmed_plays")
"""The session CSV's columns; the first eight are what ``study analyze`` needs."""
CSV_COLUMNS_V1 = CSV_COLUMNS[:-1]
"""The columns of sessions started before ``unconfirmed_plays`` (read, and continued, as they are)."""

ONSET_DEFINITION = ("rt_ms runs from the host's receipt of the glove's Ack of the Play command, which the "
                    "firmware sends right after switching on the pattern's first motors")

_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_PLAN_KEYS = {"format", "subject", "session", "seed", "repeats", "order_mode", "created", "onset", "iti_ms", "feedback",
              "counterbalance", "patterns", "order", "practice_order"}


class SessionError(Exception):
    """A session cannot be started or continued; the message says what to do."""


def check_id(value: str, what: str) -> str:
    """``value`` if it is usable in a file name (letters, digits, ``_ . -``), else SessionError."""
    if not _ID.match(value or ""):
        raise SessionError(f"{what} {value!r}: use 1-64 letters, digits, '_', '.' or '-' (it names the files)")
    return value


@dataclass(frozen=True)
class SessionPlan:
    """What a session presents, fixed when it starts.

    Attributes
    ----------
    subject, session : str
    seed : int
        Seed of the trial order.
    repeats : int
        Presentations of each pattern.
    order_mode : str
        ``"shuffled"`` or ``"blocked"`` (see :mod:`swarmtouch.study.design`).
    order : tuple of str
        The pattern name of every trial, trial 1 first.
    patterns : tuple of StudyPattern
    created : str
        ISO 8601 time the session started.
    onset : str
        What ``rt_ms`` is measured from.
    iti_ms : int or None
        Inter-trial interval of the first sitting [ms] (None in plans of older versions).
    feedback : bool or None
        Whether the right answer was shown after each trial.
    counterbalance : int or None
        The participant's counterbalancing number (Latin-square row, key rotation).
    practice_order : tuple of str
        The scored practice block's patterns (``--practice N``), saved apart and never analysed.
    provenance : dict
        ``glove`` (firmware, protocol, calibration duties), ``software`` (SwarmTouch version, git
        commit, Python), ``training`` and ``resumed`` (later sittings), as
        :mod:`swarmtouch.study.sitting` records them.
    """

    subject: str
    session: str
    seed: int
    repeats: int
    order_mode: str
    order: tuple[str, ...]
    patterns: tuple[StudyPattern, ...]
    created: str
    onset: str = ONSET_DEFINITION
    iti_ms: int | None = None
    feedback: bool | None = None
    counterbalance: int | None = None
    practice_order: tuple[str, ...] = ()
    provenance: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        names = {p.name for p in self.patterns}
        unknown = sorted(set(self.order) - names) + sorted(set(self.practice_order) - names)
        if unknown:
            raise SessionError(f"the plan's order names {unknown}, which is not among its patterns")

    def pattern(self, name: str) -> StudyPattern:
        """The pattern called ``name``."""
        return next(p for p in self.patterns if p.name == name)

    def to_json(self) -> str:
        return json.dumps({"format": PLAN_FORMAT, "subject": self.subject, "session": self.session,
                           "seed": self.seed, "repeats": self.repeats, "order_mode": self.order_mode,
                           "created": self.created, "onset": self.onset,
                           "iti_ms": self.iti_ms, "feedback": self.feedback, "counterbalance": self.counterbalance,
                           **{k: v for k, v in self.provenance.items() if k not in _PLAN_KEYS},
                           "patterns": [p.to_dict() for p in self.patterns], "order": list(self.order),
                           "practice_order": list(self.practice_order)}, indent=1)

    @classmethod
    def from_json(cls, text: str, source: str) -> "SessionPlan":
        try:
            raw = json.loads(text)
            if raw.get("format") != PLAN_FORMAT:
                raise SessionError(f"{source}: plan format {raw.get('format')!r}, this version reads {PLAN_FORMAT}")
            return cls(raw["subject"], raw["session"], int(raw["seed"]), int(raw["repeats"]), raw["order_mode"],
                       tuple(raw["order"]), tuple(StudyPattern.from_dict(p) for p in raw["patterns"]),
                       raw["created"], raw.get("onset", ONSET_DEFINITION), raw.get("iti_ms"), raw.get("feedback"),
                       raw.get("counterbalance"), tuple(raw.get("practice_order", ())),
                       {k: v for k, v in raw.items() if k not in _PLAN_KEYS})
        except (ValueError, KeyError, TypeError) as exc:
            raise SessionError(f"{source} is not a readable session plan ({exc}); it was edited or damaged") from None


@dataclass(frozen=True)
class TrialRecord:
    """One answered trial, as a CSV row.

    Attributes
    ----------
    trial : int
        1-based position in the plan's order.
    pattern, response : str
        What was played and what the participant answered.
    rt_ms : float
        From the onset (see :data:`ONSET_DEFINITION`) to the key press [ms].
    timestamp : str
        ISO 8601 local time of the answer.
    key : str
        The key pressed.
    pattern_id : int
        What the glove was told to play.
    presentations : int
        Times the glove started this trial's pattern (it acknowledged the Play, or reported it
        STARTED): more than 1 when a pause, a lost link or a lost reply interrupted it before
        the answer.
    glove_onset_ms : int or None
        The glove's clock in its STARTED event (None if the event did not arrive).
    unconfirmed_plays : int
        Plays of this trial sent to the glove that it neither acknowledged nor reported started
        (every reply lost): the participant may have felt them. Not in ``presentations``.
    """

    subject: str
    session: str
    trial: int
    pattern: str
    response: str
    rt_ms: float
    timestamp: str
    key: str
    pattern_id: int
    presentations: int = 1
    glove_onset_ms: int | None = None
    unconfirmed_plays: int = 0

    @property
    def correct(self) -> bool:
        return self.pattern == self.response

    def row(self) -> list[Any]:
        return [self.subject, self.session, self.trial, self.pattern, self.response, int(self.correct),
                f"{self.rt_ms:.1f}", self.timestamp, self.key, self.pattern_id, self.presentations,
                "" if self.glove_onset_ms is None else self.glove_onset_ms, self.unconfirmed_plays]


def session_paths(data_dir: Path, subject: str, session: str) -> tuple[Path, Path]:
    """``(csv_path, plan_path)`` of a subject's session."""
    stem = f"{check_id(subject, 'subject')}_{check_id(session, 'session')}"
    return data_dir / f"{stem}.csv", data_dir / f"{stem}.plan.json"


def _utf8(path: Path, data: bytes) -> str:
    """``data`` decoded, or SessionError naming ``path`` if it is not UTF-8 (an edited or damaged file)."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SessionError(f"{path}: not UTF-8 text (byte {exc.start}); it was edited or damaged: restore it, or start "
                           "another --session (nothing was changed)") from None


def _write_synced(path: Path, text: str) -> None:
    """Write a whole file so that it exists complete or not at all (temporary file, fsync, rename)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


@dataclass
class SessionLog:
    """A session's CSV, open for appending trials.

    Use :meth:`create` for a new session and :meth:`resume` to continue one.

    Attributes
    ----------
    plan : SessionPlan
    csv_path : Path
    completed : list of TrialRecord
        Trials already in the file (read at resume), then every appended one.
    notes : list of str
        What resume found and repaired (an incomplete last line), for the user.
    """

    plan: SessionPlan
    csv_path: Path
    completed: list[TrialRecord] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    v1_columns: bool = False  # a session started before unconfirmed_plays: its rows keep its header's columns
    _file: io.TextIOWrapper | None = None

    @property
    def next_trial(self) -> int:
        """The 1-based number of the next trial to run (``len(plan.order) + 1`` when done)."""
        return len(self.completed) + 1

    @property
    def done(self) -> bool:
        return len(self.completed) >= len(self.plan.order)

    @classmethod
    def create(cls, csv_path: Path, plan_path: Path, plan: SessionPlan) -> "SessionLog":
        """Start a new session; refuses to touch an existing one.

        Raises
        ------
        SessionError
            If the session's files exist already (continue it with --resume, or choose another
            --session).
        """
        for path in (csv_path, plan_path):
            if path.exists():
                raise SessionError(f"{path} exists: continue that session with --resume, or start another with "
                                   "--session NAME (nothing was changed)")
        csv_path.parent.mkdir(parents=True, exist_ok=True)
        _write_synced(plan_path, plan.to_json())
        _write_synced(csv_path, ",".join(CSV_COLUMNS) + "\n")
        log = cls(plan, csv_path)
        log._open()
        return log

    @classmethod
    def resume(cls, csv_path: Path, plan_path: Path) -> "SessionLog":
        """Continue a session: read its plan and trials, and check they agree.

        An incomplete last line (the process was killed while writing it) is removed, and that
        trial is run again.

        Raises
        ------
        SessionError
            If the files are missing, or the trials do not follow the plan.
        """
        if not plan_path.exists() or not csv_path.exists():
            missing = plan_path if not plan_path.exists() else csv_path
            raise SessionError(f"nothing to resume: {missing} does not exist (start the session without --resume)")
        plan = SessionPlan.from_json(_utf8(plan_path, plan_path.read_bytes()), str(plan_path))
        data = csv_path.read_bytes()
        _utf8(csv_path, data)
        notes = []
        if data and not data.endswith(b"\n"):
            keep = data.rfind(b"\n") + 1
            with open(csv_path, "r+b") as f:
                f.truncate(keep)
                f.flush()
                os.fsync(f.fileno())
            notes.append(f"{csv_path}: removed an incomplete last line (written when the run was stopped): "
                         f"{data[keep:].decode('utf-8', 'replace')!r}")
            data = data[:keep]
        text = data.decode("utf-8")
        log = cls(plan, csv_path, _read_records(text, csv_path, plan), notes, has_v1_header(text))
        if log.v1_columns:
            log.notes.append(f"{csv_path}: a session of an earlier version: its new trials are written without the "
                             "unconfirmed_plays column (plays whose every reply was lost), as its header has none")
        log._open()
        return log

    def append(self, record: TrialRecord) -> None:
        """Write one trial and make it durable before returning."""
        if record.trial != self.next_trial or record.pattern != self.plan.order[record.trial - 1]:
            raise SessionError(f"trial {record.trial} ({record.pattern}) does not follow the plan: expected trial "
                               f"{self.next_trial} ({self.plan.order[self.next_trial - 1]})")
        buffer = io.StringIO()
        row = record.row()
        csv.writer(buffer, lineterminator="\n").writerow(row[:len(CSV_COLUMNS_V1)] if self.v1_columns else row)
        assert self._file is not None
        self._file.write(buffer.getvalue())  # one write of the whole line
        self._file.flush()
        os.fsync(self._file.fileno())
        self.completed.append(record)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def _open(self) -> None:
        self._file = open(self.csv_path, "a", encoding="utf-8", newline="")


def has_v1_header(text: str) -> bool:
    """Whether a session CSV's header is :data:`CSV_COLUMNS_V1` (new rows then keep its columns)."""
    return text.split("\n", 1)[0].rstrip("\r") == ",".join(CSV_COLUMNS_V1)


def _read_records(text: str, path: Path, plan: SessionPlan) -> list[TrialRecord]:
    reader = csv.DictReader(io.StringIO(text))
    if tuple(reader.fieldnames or ()) not in (CSV_COLUMNS, CSV_COLUMNS_V1):
        raise SessionError(f"{path}: its header is {reader.fieldnames}, expected {','.join(CSV_COLUMNS)}: "
                           "it is not a session file of this version")
    records: list[TrialRecord] = []
    for row in reader:
        line = reader.line_num
        number = len(records) + 1
        try:
            record = TrialRecord(row["subject"], row["session"], int(row["trial"]), row["pattern"], row["response"],
                                 float(row["rt_ms"]), row["timestamp"], row["key"], int(row["pattern_id"]),
                                 int(row["presentations"]),
                                 int(row["glove_onset_ms"]) if row["glove_onset_ms"] else None,
                                 int(row.get("unconfirmed_plays") or 0))
        except (TypeError, ValueError) as exc:
            raise SessionError(f"{path} line {line} cannot be read ({exc}): move the file aside to start over") from None
        expected = plan.order[number - 1] if number <= len(plan.order) else None
        if (record.subject, record.session) != (plan.subject, plan.session) or record.trial != number \
                or record.pattern != expected:
            raise SessionError(f"{path} line {line} has trial {record.trial} ({record.pattern}) of "
                               f"{record.subject}/{record.session}, but the plan's trial {number} is {expected} of "
                               f"{plan.subject}/{plan.session}: the file was edited or belongs to another plan")
        records.append(record)
    return records
