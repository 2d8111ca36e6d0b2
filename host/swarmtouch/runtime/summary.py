"""The end-of-run summary: how well the drones followed, how far the formation stretched, what
the glove played, and how the loop kept time."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from swarmtouch.runlog import load_run
from swarmtouch.runtime.timing import TimingSummary


def _finite(values: np.ndarray) -> np.ndarray:
    return values[np.isfinite(values)]


def summarize(run_dir: Path, config, timing: TimingSummary, faults: list[str], *, completed: bool,
              ended_by: str | None = None, exit_code: int | None = None) -> dict[str, Any]:
    """Summary of a run from its (flushed) tick log.

    Returns a JSON-ready dict: ``tracking_error_m`` (goal vs measured, RMS and max over guidance
    ticks, per drone), ``max_stretch_pct`` and ``min_stretch_pct`` (formation metric vs nominal),
    ``patterns`` (time and name of every pattern sent), ``glove_events``, ``timing`` (with the
    motion capture's silences), ``faults``, ``phases``, ``battery_min_v`` (lowest ``pm.vbat`` per
    drone), ``completed`` (flew the plan and landed every drone on command), ``ended_by`` and ``exit_code`` (:mod:`swarmtouch.runtime.outcome`).
    """
    run = load_run(run_dir)
    phase = run.ticks.get("phase", np.array([], dtype=object))
    guidance = phase == "guidance"
    t = run.ticks.get("t_s", np.array([]))
    tracking: dict[str, Any] = {}
    for drone in config.formation.drones:
        goal = np.stack([run.ticks[f"goal_{drone}_{a}_m"] for a in "xyz"], axis=1)[guidance]
        pos = np.stack([run.ticks[f"pos_{drone}_{a}_m"] for a in "xyz"], axis=1)[guidance]
        err = _finite(np.linalg.norm(goal - pos, axis=1))
        tracking[drone] = {"rms": round(float(np.sqrt(np.mean(err ** 2))), 4) if err.size else None,
                           "max": round(float(err.max()), 4) if err.size else None}
    deviation = _finite(run.ticks.get("deviation_pct", np.array([]))[guidance]) if guidance.any() else np.array([])
    battery = {}
    for drone in config.formation.drones:  # the lowest pm.vbat over the run (None: no reading)
        vbat = _finite(np.asarray(run.ticks.get(f"vbat_{drone}_v", np.array([])), dtype=float))
        battery[drone] = round(float(vbat.min()), 3) if vbat.size else None
    return {
        "run": config.name,
        "completed": completed,
        "ended_by": ended_by,
        "exit_code": exit_code,
        "phases": [e["name"] for e in run.events_of("phase")],
        # The span of the guidance ticks (a count of ticks times the period would come short by
        # every tick a loaded machine skipped).
        "guidance_s": round(float(t[guidance][-1] - t[guidance][0] + config.loop.period_s), 3) if guidance.any() else 0.0,
        "tracking_error_m": tracking,
        "max_stretch_pct": round(float(deviation.max()), 2) if deviation.size else None,
        "min_stretch_pct": round(float(deviation.min()), 2) if deviation.size else None,
        "patterns": [{"t_s": e["t_s"], "pattern": e["pattern"]} for e in run.events_of("pattern")],
        "glove_events": [{"t_s": e["t_s"], "event": e["event"], "pattern": e["pattern"]} for e in run.events_of("glove_event")],
        "timing": {k: (None if isinstance(v, float) and math.isnan(v) else (round(v, 4) if isinstance(v, float) else v))
                   for k, v in asdict(timing).items()},
        "faults": list(faults),
        "battery_min_v": battery,
    }


def describe(summary: dict[str, Any]) -> str:
    """The summary as a few lines for the console."""
    ended = "" if summary["completed"] else f", ended by {summary.get('ended_by') or 'an error'}"
    lines = [f"run '{summary['run']}': {'completed' if summary['completed'] else 'did NOT complete'}{ended} "
             f"({' -> '.join(summary['phases'])}); {summary['guidance_s']} s of guidance"]
    errors = [v["rms"] for v in summary["tracking_error_m"].values() if v["rms"] is not None]
    if errors:
        lines.append(f"  tracking error (goal vs measured): RMS {np.mean(errors) * 100:.1f} cm mean over drones, "
                     f"worst max {max(v['max'] or 0 for v in summary['tracking_error_m'].values()) * 100:.1f} cm")
    if summary["max_stretch_pct"] is not None:
        lines.append(f"  formation: stretched up to {summary['max_stretch_pct']:+.1f} %, "
                     f"contracted down to {summary['min_stretch_pct']:+.1f} % of nominal")
    patterns = ", ".join(f"{p['pattern']}@{p['t_s']:.1f}s" for p in summary["patterns"]) or "none"
    lines.append(f"  patterns sent: {patterns}")
    t = summary["timing"]
    if t["ticks"]:
        lines.append(f"  loop: latency p50 {t['latency_p50_ms']} ms, p99 {t['latency_p99_ms']} ms; "
                     f"jitter p99 {t['jitter_p99_ms']} ms; overruns {t['overruns']} of {t['ticks']} ticks")
    if t.get("mocap_silences"):
        lines.append(f"  motion capture silent {t['mocap_silences']} time(s), {t['mocap_silent_s']} s in all "
                     f"(longest gap {t['mocap_longest_gap_ms']:.0f} ms)")
    lows = {k: v for k, v in summary.get("battery_min_v", {}).items() if v is not None}
    if lows:
        lines.append("  batteries: lowest " + ", ".join(f"{k} {v:.2f} V" for k, v in lows.items()))
    for fault in summary["faults"]:
        lines.append(f"  fault: {fault}")
    return "\n".join(lines)
