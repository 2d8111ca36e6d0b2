"""What a session records about how it was run, beside its trials: the glove and software of
each sitting, the training phase, and the scored practice block.

- ``plan.json`` gets the glove's firmware and calibration duties and SwarmTouch's version and
  git commit of the first sitting (:func:`sitting`), each resumed sitting under ``resumed``, and a
  summary of every training phase under ``training``;
- ``SUBJECT_SESSION.training.jsonl``: one line per pattern felt in training (which, when, for
  how long, whether whole), then the phase's summary line; fsync'ed per line;
- ``SUBJECT_SESSION.practice.csv``: the practice block's answers, in the trials' own format,
  saved apart so that ``study analyze`` never counts them (:data:`PRACTICE_SUFFIX`).
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import replace
from datetime import datetime
from pathlib import Path
from typing import Any, Callable

from swarmtouch import provenance
from swarmtouch.study.design import trial_order
from swarmtouch.study.session import (CSV_COLUMNS, SessionLog, SessionPlan, _read_records, _write_synced,
                                     has_v1_header)
from swarmtouch.study.trials import PRACTICE_SUFFIX

TRAINING_SUFFIX = ".training.jsonl"
_CALIBRATION_TIMEOUT_S = 2.0


def practice_path(csv_path: Path) -> Path:
    return csv_path.with_name(csv_path.stem + PRACTICE_SUFFIX)


def training_path(csv_path: Path) -> Path:
    return csv_path.with_name(csv_path.stem + TRAINING_SUFFIX)


def counterbalance_number(subject: str, given: int | None) -> int | None:
    """The participant's counterbalancing number: ``given``, else the number the subject id ends in (P3 -> 3)."""
    if given is not None:
        if given < 1:
            raise ValueError(f"--counterbalance {given}: number participants from 1")
        return given
    match = re.search(r"(\d+)$", subject)
    return int(match.group(1)) if match and int(match.group(1)) >= 1 else None


def practice_order(names: list[str], trials: int, seed: int) -> tuple[str, ...]:
    """``trials`` practice trials, every pattern as equally often as the number allows, never twice in a row."""
    if trials <= 0:
        return ()
    rounds = math.ceil(trials / len(names))
    return trial_order(names, rounds, seed + 1, "blocked")[:trials]  # whole blocks first: balanced as far as it goes


def glove_facts(stimulus: Any, identity: Any) -> dict[str, Any]:
    """The glove's firmware, protocol and current calibration (what the participant really felt)."""
    facts = provenance.glove_identity(identity) if identity is not None else {"firmware": None}
    try:
        facts["calibration"] = provenance.glove_calibration(stimulus.link.get_calibration(_CALIBRATION_TIMEOUT_S))
    except Exception as exc:  # an old firmware or a lost reply: say so, do not stop the session
        facts["calibration"] = {"error": f"{type(exc).__name__}: {exc}"}
    return facts


def sitting(iti_ms: int, feedback: bool, glove: dict[str, Any], practice: int) -> dict[str, Any]:
    """One sitting's settings, glove and software, for plan.json."""
    return {"started": datetime.now().astimezone().isoformat(timespec="seconds"), "iti_ms": iti_ms,
            "feedback": feedback, "practice_trials": practice, "glove": glove, "software": provenance.software()}


def with_first_sitting(plan: SessionPlan, record: dict[str, Any]) -> SessionPlan:
    """The plan of a new session with its first sitting's facts in it."""
    facts = {"glove": record["glove"], "software": record["software"], "started": record["started"]}
    return replace(plan, iti_ms=record["iti_ms"], feedback=record["feedback"], provenance={**plan.provenance, **facts})


def append_to_plan(plan_path: Path, key: str, record: dict[str, Any]) -> None:
    """Append ``record`` to the list ``key`` of plan.json (rewritten whole, atomically)."""
    data = json.loads(plan_path.read_text(encoding="utf-8"))
    data.setdefault(key, []).append(record)
    _write_synced(plan_path, json.dumps(data, indent=1))


# ---------------------------------------------------------------------------------- training


class TrainingLog:
    """Appends what the participant felt during training, and the phase's summary.

    Parameters
    ----------
    path : Path
        The ``.training.jsonl`` file (appended to on a resumed session).
    plan_path : Path
        The session's plan.json, which gets the summary too.
    now : callable
        Wall-clock time of each play.
    """

    def __init__(self, path: Path, plan_path: Path,
                 now: Callable[[], datetime] = lambda: datetime.now().astimezone()) -> None:
        self.path = path
        self.plan_path = plan_path
        self._now = now
        self.plays: list[dict[str, Any]] = []
        self._started = now()

    def felt(self, pattern: str, felt_ms: float, whole: bool, via: str) -> None:
        """One play: ``pattern`` felt for ``felt_ms``; ``whole`` unless a key cut it; ``via`` "key" or "all"."""
        record = {"kind": "play", "t": self._now().isoformat(timespec="milliseconds"), "pattern": pattern,
                  "felt_ms": round(felt_ms, 1), "whole": whole, "via": via}
        self.plays.append(record)
        self._write(record)

    def summary(self) -> dict[str, Any]:
        """Plays and felt time per pattern, and the phase's length."""
        per: dict[str, dict[str, Any]] = {}
        for p in self.plays:
            entry = per.setdefault(p["pattern"], {"plays": 0, "whole": 0, "felt_ms": 0.0})
            entry["plays"] += 1
            entry["whole"] += int(p["whole"])
            entry["felt_ms"] = round(entry["felt_ms"] + p["felt_ms"], 1)
        return {"kind": "summary", "started": self._started.isoformat(timespec="seconds"),
                "duration_s": round((self._now() - self._started).total_seconds(), 3), "patterns": per}

    def close(self) -> dict[str, Any]:
        """Write the summary line and add it to plan.json's ``training``; returns it."""
        summary = self.summary()
        self._write(summary)
        append_to_plan(self.plan_path, "training", summary)
        return summary

    def _write(self, record: dict[str, Any]) -> None:
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())


# ---------------------------------------------------------------------------------- practice


def open_practice(csv_path: Path, plan: SessionPlan) -> SessionLog | None:
    """The practice block's log (its own CSV), continued where it stopped; None when there is none to run."""
    if not plan.practice_order:
        return None
    path = practice_path(csv_path)
    practice_plan = replace(plan, order=plan.practice_order, practice_order=())
    v1 = False
    if path.exists():
        text = path.read_text(encoding="utf-8")
        records, v1 = _read_records(text, path, practice_plan), has_v1_header(text)
    else:
        _write_synced(path, ",".join(CSV_COLUMNS) + "\n")
        records = []
    log = SessionLog(practice_plan, path, records, v1_columns=v1)
    if log.done:
        return None
    log._open()
    return log
