"""Read session CSVs for analysis, refusing anything that would be silently mis-analysed.

Only the columns ``subject, session, trial, pattern, response, correct, rt_ms`` are needed, so
CSVs from other tools (or typed in by hand) can be analysed too; of the others only
``pattern_id`` is read (to order custom patterns in reports).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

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


def read_trials(path: Path) -> list[Trial]:
    """Every trial in one CSV.

    Raises
    ------
    StudyDataError
        For a missing column, an unreadable value, or a ``correct`` that contradicts
        ``pattern == response``.
    """
    try:
        handle = open(path, newline="", encoding="utf-8")
    except OSError as exc:
        raise StudyDataError(f"cannot read {path}: {exc.strerror}") from None
    with handle:
        reader = csv.DictReader(handle)
        missing = [c for c in REQUIRED_COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise StudyDataError(f"{path}: no column {', '.join(missing)} (the columns needed are "
                                 f"{', '.join(REQUIRED_COLUMNS)})")
        trials = []
        for row in reader:
            where = f"{path}:{reader.line_num}"
            if not any((v or "").strip() for v in row.values()):
                continue
            values = {c: (row[c] or "").strip() for c in REQUIRED_COLUMNS}
            for column in ("subject", "session", "pattern", "response"):
                if not values[column]:
                    raise StudyDataError(f"{where}: {column} is empty")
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


def load_trials(paths: Sequence[Path]) -> list[Trial]:
    """The trials of every file (directories stand for their CSVs), checked for duplicates.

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
        for trial in read_trials(path):
            key = (trial.subject, trial.session, trial.trial)
            if key in seen:
                raise StudyDataError(f"{trial.where} repeats subject {trial.subject} session {trial.session} trial "
                                     f"{trial.trial} of {seen[key]}: name each session's file once")
            seen[key] = trial.where
            trials.append(trial)
    if not trials:
        raise StudyDataError(f"no trials in {', '.join(map(str, files))}")
    return trials
