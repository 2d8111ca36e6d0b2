"""A constant-velocity Kalman filter for timestamped samples (positions, or any signal and its rate).

Used for the hand velocity (3 axes) and for the rate of change of the formation metric (1 axis).
The model per axis is a double integrator driven by white acceleration noise of spectral density
``q``, observed with noise variance ``r``:

- over any interval ``dt`` (taken from the sample times, so jittery, late and missing samples are
  handled exactly) the prediction is ``p += v dt`` and the covariance grows by
  ``q [[dt^3/3, dt^2/2], [dt^2/2, dt]]``;
- each sample corrects ``p`` and ``v`` with the Kalman gains.

All axes share the sample times and noise, so they share one 2x2 covariance: the filter costs a
few dozen float operations per sample, done in plain Python because numpy's per-call overhead
would dominate at this size.

The tuning is given as a bandwidth: for the continuous-time steady state, ``q = w^4 r T``
(``w = 2 pi bandwidth_hz``, ``T`` the nominal sample period) makes the velocity estimate a
second-order Butterworth low-pass of the true velocity with corner ``w``, whose group delay at low
frequency is ``sqrt(2) / w`` (45 ms at 5 Hz) and whose velocity error for a constant velocity is
zero.
"""

from __future__ import annotations

import math


def butterworth_delay_s(bandwidth_hz: float) -> float:
    """Low-frequency group delay ``sqrt(2) / (2 pi f)`` [s] of the velocity estimate."""
    return math.sqrt(2.0) / (2.0 * math.pi * bandwidth_hz)


class ConstantVelocityFilter:
    """Constant-velocity Kalman filter over ``n_axes`` axes with a shared covariance.

    Parameters
    ----------
    n_axes : int
        Number of independent axes (3 for a position, 1 for a scalar signal).
    bandwidth_hz : float
        Corner frequency of the velocity estimate [Hz].
    measurement_std : float
        Standard deviation of a sample (unit of the signal, e.g. m).
    nominal_period_s : float
        Sample period the bandwidth is tuned for [s]; samples may come at any times.
    initial_rate_std : float
        Standard deviation of the rate when the filter (re)starts (signal unit per second); it
        sets how fast the first samples pull the rate away from zero.
    """

    def __init__(self, n_axes: int, bandwidth_hz: float, measurement_std: float,
                 nominal_period_s: float, initial_rate_std: float) -> None:
        self.n_axes = n_axes
        self.r = measurement_std ** 2
        omega = 2.0 * math.pi * bandwidth_hz
        self.q = omega ** 4 * self.r * nominal_period_s
        self.initial_rate_var = initial_rate_std ** 2
        self.pos = [0.0] * n_axes
        self.rate = [0.0] * n_axes
        self.stamp_s = math.nan
        self.started = False
        self._p00 = self._p01 = self._p11 = 0.0

    def start(self, stamp_s: float, sample) -> None:
        """(Re)start at ``sample`` with zero rate: no history, so no rate spike."""
        self.pos = [float(v) for v in sample]
        self.rate = [0.0] * self.n_axes
        self.stamp_s = float(stamp_s)
        self._p00, self._p01, self._p11 = self.r, 0.0, self.initial_rate_var
        self.started = True

    def predict_to(self, stamp_s: float) -> list[float]:
        """Position extrapolated to ``stamp_s`` with the current rate (the filter is unchanged)."""
        dt = stamp_s - self.stamp_s
        return [p + v * dt for p, v in zip(self.pos, self.rate)]

    def innovation(self, stamp_s: float, sample) -> list[float]:
        """``sample`` minus the prediction at ``stamp_s`` (for gating before :meth:`update`)."""
        return [float(z) - p for z, p in zip(sample, self.predict_to(stamp_s))]

    def update(self, stamp_s: float, sample) -> None:
        """Fuse a sample taken at ``stamp_s`` (must be later than the last one)."""
        dt = stamp_s - self.stamp_s
        q = self.q
        p00, p01, p11 = self._p00, self._p01, self._p11
        # Predict the shared covariance over dt (white-acceleration model, exact).
        p00 = p00 + dt * (2.0 * p01 + dt * p11) + q * dt ** 3 / 3.0
        p01 = p01 + dt * p11 + q * dt * dt / 2.0
        p11 = p11 + q * dt
        s = p00 + self.r
        k0, k1 = p00 / s, p01 / s
        pos, rate = self.pos, self.rate
        for i in range(self.n_axes):
            predicted = pos[i] + rate[i] * dt
            innovation = float(sample[i]) - predicted
            pos[i] = predicted + k0 * innovation
            rate[i] = rate[i] + k1 * innovation
        self._p00 = (1.0 - k0) * p00
        self._p11 = p11 - k1 * p01
        self._p01 = (1.0 - k0) * p01
        self.stamp_s = float(stamp_s)
