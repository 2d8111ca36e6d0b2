"""Read session CSVs for analysis, refusing anything that would be silently mis-analysed.

Only the columns ``subject, session, trial, pattern, response, correct, rt_ms`` are needed, so
CSVs from other tools (or typed in by hand) can be analysed too; of the others only
``pattern_id`` is read (to order custom patterns in reports).

Files must be UTF-8; a UTF-8 byte-order mark (Excel's "CSV UTF-8") is accepted and dropped, since
it changes no value. Corrupt data is refused, never averaged: a line with fewer or more cells than
the header (a truncated last line after a crash: ``rt_ms`` 9 instead of 900), a session file whose
last line has no newline, and pattern or answer names that are not in the session's plan (or, for
files without a plan, the spec's built-in patterns).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from swarmtouch.protocol import BUILTIN_PATTERNS
from swarmtouch.study.session import CSV_COLUMNS as SESSION_COLUMNS
from swarmtouch.study.session import CSV_COLUMNS_V1
from swarmtouch.study.session import SessionError, SessionPlan

REQUIRED_COLUMNS = ("subject", "session", "trial", "pattern", "response", "correct", "rt_ms")
_TRUE = {"1", "true", "yes"}
_FALSE = {"0", "false", "no"}


class StudyDataError(ValueError):
    """The data cannot be analysed as it is; the message names the file and line and the fix."""


@dataclass(frozen=True)
class Trial:
    """One answered trial.

    Attributes
    ----------
    subject, session : str
    trial : int
    pattern, response : str
        What was played, what was answered.
    rt_ms : float or None
        Response time [ms]; None when the file has none for this trial.
    where : str
        ``file:line``, for messages.
    pattern_id : int or None
        What the glove played, when the file says (it orders custom patterns in reports).
    """

    subject: str
    session: str
    trial: int
    pattern: str
    response: str
    rt_ms: float | None
    where: str
    pattern_id: int | None = None

    @property
    def correct(self) -> bool:
        return self.pattern == self.response


PRACTICE_SUFFIX = ".practice.csv"
"""``study run --practice`` blocks: never analysed (see :mod:`swarmtouch.study.sitting`)."""


def csv_files(paths: Iterable[Path]) -> list[Path]:
    """The CSV files named, with a directory standing for the ``*.csv`` files in it (practice blocks left out)."""
    files: list[Path] = []
    for path in paths:
        if path.name.endswith(PRACTICE_SUFFIX) and not path.is_dir():
            raise StudyDataError(f"{path} is a practice block: practice trials are not analysed (leave the file out)")
        if path.is_dir():
            found = sorted(p for p in path.glob("*.csv") if not p.name.endswith(PRACTICE_SUFFIX))
            if not found:
                raise StudyDataError(f"{path}: no .csv files in this directory")
            files.extend(found)
        elif path.exists():
            files.append(path)
        else:
            raise StudyDataError(f"{path}: no such file")
    return files


def _flag(value: str, where: str) -> bool:
    text = value.strip().lower()
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    raise StudyDataError(f"{where}: correct = {value!r}: expected 1 or 0")


def _file_text(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise StudyDataError(f"cannot read {path}: {exc.strerror}") from None


def allowed_patterns(path: Path) -> tuple[frozenset[str], str]:
    """The pattern names a session file may contain, and where they come from.

    A session CSV written by ``study run`` has its plan next to it (``S1_1.csv`` and
    ``S1_1.plan.json``): its patterns are the allowed names. Without a plan, only the protocol
    spec's built-in patterns are.
    """
    plan_path = path.with_name(path.stem + ".plan.json")
    if plan_path.is_file():
        try:
            plan = SessionPlan.from_json(plan_path.read_text(encoding="utf-8"), str(plan_path))
        except (SessionError, OSError, UnicodeDecodeError) as exc:
            raise StudyDataError(f"{plan_path}: cannot read the session's plan ({exc})") from None
        return frozenset(p.name for p in plan.patterns), f"the patterns of its plan {plan_path.name}"
    return frozenset(BUILTIN_PATTERNS), "the spec's built-in patterns (no .plan.json next to the file)"


def read_trials(path: Path) -> list[Trial]:
    """Every trial in one CSV (UTF-8; a byte-order mark, as Excel writes, is accepted).

    Raises
    ------
    StudyDataError
        For a file that is not UTF-8 text, a missing column, a line with fewer or more cells
        than the header (a truncated last line after a crash), an unreadable value, a pattern
        or answer not in the session's plan (or the spec), or a ``correct`` that contradicts
        ``pattern == response``.
    """
    data = _file_text(path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise StudyDataError(f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); save it "
                             "as UTF-8 CSV") from None
    allowed, allowed_from = allowed_patterns(path)
    reader = csv.DictReader(io.StringIO(text, newline=""))
    try:
        return _rows(reader, path, text, allowed, allowed_from)
    except csv.Error as exc:
        raise StudyDataError(f"{path}:{reader.line_num}: not a CSV line ({exc})") from None


def _rows(reader: csv.DictReader, path: Path, text: str, allowed: frozenset[str], allowed_from: str) -> list[Trial]:
    missing = [c for c in REQUIRED_COLUMNS if c not in (reader.fieldnames or ())]
    if missing:
        raise StudyDataError(f"{path}: no column {', '.join(missing)} (the columns needed are "
                             f"{', '.join(REQUIRED_COLUMNS)})")
    width = len(reader.fieldnames or ())
    # A session file is written whole lines at a time, each ending in a newline: a last line
    # without one was cut off by a crash, even when its cells look complete.
    session_file = tuple(reader.fieldnames or ()) in (SESSION_COLUMNS, CSV_COLUMNS_V1)
    trials = []
    for row in reader:
        where = f"{path}:{reader.line_num}"
        if not any((v or "").strip() for v in row.values() if isinstance(v, str)):
            continue
        cells = sum(v is not None for k, v in row.items() if k is not None) + len(row.get(None) or ())
        if cells != width or (session_file and not text.endswith(("\n", "\r"))
                              and reader.line_num == text.count("\n") + 1):
            raise StudyDataError(f"{where}: {cells} cells where the header has {width}: an incomplete line (was the "
                                 "session stopped while writing it?); resume the session with `swarmtouch study run "
                                 "--resume`, which removes it, or delete that line")
        values = {c: (row[c] or "").strip() for c in REQUIRED_COLUMNS}
        for column in ("subject", "session", "pattern", "response"):
            if not values[column]:
                raise StudyDataError(f"{where}: {column} is empty")
        for column in ("pattern", "response"):
            if values[column] not in allowed:
                raise StudyDataError(f"{where}: {column} {values[column]!r} is not one of {allowed_from} "
                                     f"({', '.join(sorted(allowed))}): fix the row, or put the session's plan file "
                                     "next to it")
        try:
            number = int(values["trial"])
        except ValueError:
            raise StudyDataError(f"{where}: trial = {values['trial']!r}: expected a whole number") from None
        rt_ms: float | None = None
        if values["rt_ms"]:
            try:
                rt_ms = float(values["rt_ms"])
            except ValueError:
                raise StudyDataError(f"{where}: rt_ms = {values['rt_ms']!r}: expected milliseconds") from None
            if not math.isfinite(rt_ms) or rt_ms < 0:
                raise StudyDataError(f"{where}: rt_ms = {values['rt_ms']!r}: expected milliseconds >= 0")
        raw_id = (row.get("pattern_id") or "").strip()
        trial = Trial(values["subject"], values["session"], number, values["pattern"], values["response"],
                      rt_ms, where, int(raw_id) if raw_id.isdigit() else None)
        if _flag(values["correct"], where) != trial.correct:
            raise StudyDataError(f"{where}: correct = {values['correct']} but pattern {trial.pattern} and response "
                                 f"{trial.response} say otherwise: fix the row (was the file edited?)")
        trials.append(trial)
    return trials


def load_trials(paths: Sequence[Path], notes: list[str] | None = None) -> list[Trial]:
    """The trials of every file (directories stand for their CSVs), checked for duplicates.

    ``notes``, if given, gets a line for every file without trials (a session stopped before
    its first answer), so that the report names it instead of the file vanishing silently.

    Raises
    ------
    StudyDataError
        For unreadable files, or one trial (subject, session, trial number) found twice, which
        happens when a file is named twice or copied.
    """
    trials: list[Trial] = []
    seen: dict[tuple[str, str, int], str] = {}
    files = csv_files(paths)
    if not files:
        raise StudyDataError("no files to analyse")
    for path in files:
        found = read_trials(path)
        if not found and notes is not None:
            notes.append(f"{path}: no trials, only the header (a session stopped before its first answer); left out")
        for trial in found:
            key = (trial.subject, trial.session, trial.trial)
            if key in seen:
                raise StudyDataError(f"{trial.where} repeats subject {trial.subject} session {trial.session} trial "
                                     f"{trial.trial} of {seen[key]}: name each session's file once")
            seen[key] = trial.where
            trials.append(trial)
    if not trials:
        raise StudyDataError(f"no trials in {', '.join(map(str, files))}")
    return trials
