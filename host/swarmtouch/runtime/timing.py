"""Per-tick timing of the control loop: latency from mocap arrival to the last setpoint sent,
tick period jitter, overruns, and the motion capture's silences."""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

#: A gap between motion-capture frames longer than this [s] counts as silence (ten frames at
#: the paper's 80 Hz; the runtime holds the formation after ``loop.hand_lost_hold_s``).
MOCAP_SILENCE_S = 0.125


@dataclass(frozen=True)
class TimingSummary:
    """Timing of a run's ticks.

    Attributes
    ----------
    ticks : int
        Ticks measured.
    latency_p50_ms, latency_p99_ms, latency_max_ms : float
        Mocap frame arrival to the last setpoint of the tick handed to the links [ms], over the
        ticks that sent setpoints from a frame no earlier tick had used (a tick after the motion
        capture fell silent has no latency: the silence is counted below instead).
    period_p50_ms, jitter_p99_ms : float
        Tick start-to-start period, and the 99th percentile of its deviation from nominal [ms].
    work_p99_ms : float
        Time spent in a tick's work [ms].
    overruns : int
        Ticks whose work outlasted the period (the next tick started late).
    mocap_longest_gap_ms : float
        Longest time between two motion-capture frames (or from the last frame to the run's end).
    mocap_silent_s : float
        Total time in gaps longer than :data:`MOCAP_SILENCE_S`.
    mocap_silences : int
        How many such gaps.
    """

    ticks: int
    latency_p50_ms: float
    latency_p99_ms: float
    latency_max_ms: float
    period_p50_ms: float
    jitter_p99_ms: float
    work_p99_ms: float
    overruns: int
    mocap_longest_gap_ms: float = math.nan
    mocap_silent_s: float = 0.0
    mocap_silences: int = 0

    def describe(self) -> str:
        """One line for the console."""
        return (f"loop latency p50 {self.latency_p50_ms:.2f} ms, p99 {self.latency_p99_ms:.2f} ms; "
                f"period p50 {self.period_p50_ms:.2f} ms, jitter p99 {self.jitter_p99_ms:.2f} ms; "
                f"work p99 {self.work_p99_ms:.2f} ms; overruns {self.overruns} of {self.ticks} ticks")


class TickTimer:
    """Collects the timing of every tick (cheap: appends to preallocated arrays).

    Parameters
    ----------
    period_s : float
        Nominal tick period [s].
    capacity : int
        Ticks to keep (older ones are overwritten, so a long run stays bounded).
    """

    def __init__(self, period_s: float, capacity: int = 1 << 18) -> None:
        self.period_s = period_s
        self._latency = np.full(capacity, np.nan)
        self._period = np.full(capacity, np.nan)
        self._work = np.full(capacity, np.nan)
        self._n = 0
        self._last_start: float | None = None
        self.overruns = 0
        self._last_frame_s: float | None = None
        self._longest_gap_s = math.nan
        self._silent_s = 0.0
        self._silences = 0

    def frame(self, arrival_s: float) -> None:
        """Note a new motion-capture frame that arrived at ``arrival_s`` [s]."""
        if self._last_frame_s is not None:
            self._gap(arrival_s - self._last_frame_s)
        self._last_frame_s = arrival_s

    def _gap(self, gap_s: float) -> None:
        if not gap_s <= self._longest_gap_s:  # also replaces the initial NaN
            self._longest_gap_s = gap_s
        if gap_s > MOCAP_SILENCE_S:
            self._silent_s += gap_s
            self._silences += 1

    def record(self, start_s: float, sent_s: float, end_s: float,
               mocap_arrival_s: float | None) -> tuple[float, float, bool]:
        """Record one tick: it started at ``start_s``, handed its last setpoint over at ``sent_s``
        and finished at ``end_s``, using a frame that arrived at ``mocap_arrival_s`` (None when it
        sent no setpoints). Returns (latency_ms, period_ms, overrun) for the log (NaN if unknown)."""
        i = self._n % len(self._latency)
        latency_ms = (sent_s - mocap_arrival_s) * 1e3 if mocap_arrival_s is not None else float("nan")
        period_ms = (start_s - self._last_start) * 1e3 if self._last_start is not None else float("nan")
        work_s = end_s - start_s
        overrun = work_s > self.period_s
        self.overruns += overrun
        self._latency[i], self._period[i], self._work[i] = latency_ms, period_ms, work_s * 1e3
        self._last_start = start_s
        self._n += 1
        return latency_ms, period_ms, overrun

    def summary(self) -> TimingSummary:
        """Percentiles over the ticks kept (a mocap silence still going on ends at the last tick)."""
        n = min(self._n, len(self._latency))
        longest, silent, silences = self._longest_gap_s, self._silent_s, self._silences
        end_s = self._last_start
        if end_s is not None and self._last_frame_s is not None:
            open_gap = end_s - self._last_frame_s
            longest = open_gap if not open_gap <= longest else longest
            if open_gap > MOCAP_SILENCE_S:
                silent, silences = silent + open_gap, silences + 1

        def pct(values: np.ndarray, q: float) -> float:
            finite = values[:n][np.isfinite(values[:n])]
            return float(np.percentile(finite, q)) if finite.size else float("nan")

        nominal_ms = self.period_s * 1e3
        jitter = np.abs(self._period[:n] - nominal_ms)
        return TimingSummary(
            ticks=self._n,
            latency_p50_ms=pct(self._latency, 50), latency_p99_ms=pct(self._latency, 99),
            latency_max_ms=pct(self._latency, 100),
            period_p50_ms=pct(self._period, 50), jitter_p99_ms=pct(jitter, 99),
            work_p99_ms=pct(self._work, 99), overruns=self.overruns,
            mocap_longest_gap_ms=longest * 1e3, mocap_silent_s=silent, mocap_silences=silences,
        )
