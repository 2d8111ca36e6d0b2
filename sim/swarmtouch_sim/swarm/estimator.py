"""The onboard state estimate the controller flies on, and its Kalman-style variance.

See :class:`~swarmtouch_sim.swarm.config.EstimatorParams` for the two position sources. The
attitude estimate is the true attitude: onboard gyro fusion is far better than anything the
position loops can feel.
"""

from __future__ import annotations

import numpy as np

from swarmtouch_sim.swarm.config import EstimatorParams


class Estimators:
    """Estimated position and velocity with per-axis variance, per drone."""

    def __init__(self, true_pos_m: np.ndarray, params: EstimatorParams,
                 rng: np.random.Generator, dt_control_s: float = 0.01) -> None:
        n = true_pos_m.shape[0]
        self.p = params
        self.rng = rng
        self.pos_m = true_pos_m.copy()
        self.vel_mps = np.zeros((n, 3))
        # Per-axis covariance of (position, velocity): var_m2, cov and vel_var.
        self.var_m2 = np.full((n, 3), params.initial_variance_m2)
        self._cov = np.zeros((n, 3))
        self._vel_var = np.full((n, 3), params.initial_velocity_variance_m2ps2)
        self.accel_bias_mps2 = rng.normal(0.0, params.accel_bias_std_mps2, (n, 3))
        self.extpos_m = np.full((n, 3), np.nan)
        self.extpos_time_s = np.full(n, -np.inf)
        self.extpos_count = np.zeros(n, dtype=np.int64)
        self._pending = np.zeros(n, dtype=bool)
        self._next_onboard_s = 0.0
        # The tracking chain's delay line: true positions at each control tick, read back
        # ``latency_ticks`` later (one ring buffer, no allocation per tick).
        self._latency_ticks = 0
        self._ring: np.ndarray | None = None
        self._ring_at = 0
        self._measured_m = true_pos_m.copy()
        ticks = int(round(self.p.measurement_latency_s / dt_control_s))
        self._latency_ticks = ticks
        self._ring = np.repeat(self.pos_m[None], ticks + 1, axis=0) if ticks else None
        self._sample_every = max(int(round(1.0 / (self.p.measurement_rate_hz * dt_control_s))), 1)
        self._tick = 0

    def reset(self, i: int, true_pos_m: np.ndarray) -> None:
        """``kalman.resetEstimation``: restart from the drone's position with large variance."""
        source = self.extpos_m[i] if np.all(np.isfinite(self.extpos_m[i])) else true_pos_m
        if self.p.position_source == "onboard":
            source = true_pos_m
        self.pos_m[i] = source
        self.vel_mps[i] = 0.0
        self.var_m2[i] = self.p.initial_variance_m2
        self._cov[i] = 0.0
        self._vel_var[i] = self.p.initial_velocity_variance_m2ps2

    def measure_extpos(self, i: int, pos_m: np.ndarray, t_s: float) -> None:
        """Record an external position (``extpos``/``extpose``) for the next update."""
        self.extpos_m[i] = pos_m
        self.extpos_time_s[i] = t_s
        self.extpos_count[i] += 1
        self._pending[i] = True

    def _tracked(self, true_pos_m: np.ndarray) -> np.ndarray:
        """Position as the tracking system delivers it: sampled, then delayed."""
        ring = self._ring
        if ring is None:
            out = true_pos_m
        else:
            ring[self._ring_at] = true_pos_m
            self._ring_at = (self._ring_at + 1) % ring.shape[0]
            out = ring[self._ring_at]  # the oldest entry: latency_ticks ago
        if self._sample_every > 1:
            if self._tick % self._sample_every == 0:
                self._measured_m = out.copy()
            self._tick += 1
            return self._measured_m
        return out

    def _predict_covariance(self, dt_s: float) -> None:
        q = self.p.accel_noise_psd
        self.var_m2 += 2.0 * self._cov * dt_s + self._vel_var * dt_s ** 2 + q * dt_s ** 3 / 3.0
        self._cov += self._vel_var * dt_s + q * dt_s ** 2 / 2.0
        self._vel_var += q * dt_s

    def _shrink(self, mask: np.ndarray) -> None:
        """Kalman covariance update for a position measurement on the masked drones."""
        r = self.p.measurement_std_m ** 2
        pp, pv = self.var_m2[mask], self._cov[mask]
        s = pp + r
        self._vel_var[mask] -= pv * pv / s
        self.var_m2[mask] = pp * r / s
        self._cov[mask] = pv * r / s

    def update(self, dt_s: float, t_s: float, true_pos_m: np.ndarray, true_vel_mps: np.ndarray,
               true_acc_mps2: np.ndarray, on_ground: np.ndarray) -> None:
        """Advance the estimates by one control period."""
        self._predict_covariance(dt_s)
        if self.p.position_source == "onboard":
            noise = self.p.position_noise_std_m
            self.pos_m = self._tracked(true_pos_m) + (
                self.rng.normal(0.0, noise, true_pos_m.shape) if noise else 0.0)
            self.vel_mps = true_vel_mps.copy()
            if t_s + 1e-9 >= self._next_onboard_s:
                self._shrink(np.ones(self.var_m2.shape[0], dtype=bool))
                self._next_onboard_s = t_s + 1.0 / self.p.measurement_rate_hz
            if self._pending.any():
                self._pending[:] = False
            return
        # Dead-reckon with the (biased) accelerometer, then pull towards fresh measurements.
        acc = np.where(on_ground[:, None], 0.0, true_acc_mps2 + self.accel_bias_mps2)
        self.vel_mps = np.where(on_ground[:, None], 0.0, self.vel_mps + acc * dt_s)
        self.pos_m = self.pos_m + self.vel_mps * dt_s
        fresh = self._pending
        if fresh.any():
            innovation = self.extpos_m[fresh] - self.pos_m[fresh]
            self.pos_m[fresh] += self.p.extpos_gain * innovation
            self.vel_mps[fresh] += self.p.extpos_velocity_gain * innovation
            self._shrink(fresh)
            self._pending[:] = False
