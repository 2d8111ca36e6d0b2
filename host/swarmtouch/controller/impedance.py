"""Impedance links: the virtual mass-spring-damper of the paper (eq. 1-4), discretised exactly.

Each link and each world axis carries one model ``M x'' + D x' + K x = F`` with state
``[x, x']`` (``x`` = the link's impedance correction ``x_imp`` in metres). The force comes from the
hand: ``F = Kv * v_hand`` (eq. 3). With the paper's ``Kv < 0``, ``x_imp`` points against the hand's
velocity; :mod:`swarmtouch.controller.goals` defines how it enters the goals (the sign convention).

:func:`discretize` gives the exact zero-order-hold model for one sample time; an
:class:`ImpedanceBank` steps many links on three axes at once with the limit of eq. (4) applied
without wind-up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from swarmtouch import paramsets
from swarmtouch.paramsets import ParamSet, check_choice, check_positive, check_ranges, ranged

LIMIT_MODES = ("axis", "norm")


@dataclass(frozen=True)
class ImpedanceParams(ParamSet):
    """Parameters of one impedance link (paper defaults, section II-C).

    Attributes
    ----------
    mass_kg : float
        Virtual mass ``M`` [kg] (paper 1.9).
    damping_n_s_per_m : float
        Virtual damping ``D`` [N s/m] (paper 12.6; damping ratio 0.997 with the defaults).
    stiffness_n_per_m : float
        Virtual stiffness ``K`` [N/m] (paper 21.0).
    velocity_gain_n_s_per_m : float
        ``Kv`` of eq. (3) [N s/m]: force per hand speed. Negative (paper -7): links lag the hand.
    limit_m : float
        Bound on ``|x_imp|`` [m] (eq. 4, paper 0.25).
    limit_mode : str
        ``"axis"``: each axis bounded by ``limit_m`` (the paper); ``"norm"``: the 3-D correction
        vector bounded by ``limit_m``, so diagonal motion is bounded as tightly as straight motion.
    """

    config_path: ClassVar[str] = "impedance"

    # Ranges: a link must stay a well-behaved mass-spring-damper at the 80 Hz loop; values far
    # outside these are typos (a stiffness of 2e6 N/m, a mass of 1e-9 kg), not tuning.
    mass_kg: float = ranged(1.9, gt=0, le=100, note="paper 1.9")
    damping_n_s_per_m: float = ranged(12.6, gt=0, le=1000, note="paper 12.6")
    stiffness_n_per_m: float = ranged(21.0, gt=0, le=10000, note="paper 21")
    velocity_gain_n_s_per_m: float = ranged(-7.0, ge=-1000, le=1000, note="paper -7: links lag the hand")
    limit_m: float = ranged(0.25, gt=0, le=10, note="paper 0.25")
    limit_mode: str = "axis"

    def __post_init__(self) -> None:
        check_ranges(self)
        check_choice("limit_mode", self.limit_mode, LIMIT_MODES)

    def replace(self, mapping, path: str = "impedance") -> ImpedanceParams:
        """These parameters with the keys of ``mapping`` overridden (a link's own table)."""
        merged = {**self.__dict__, **paramsets.require_mapping(mapping, path)}
        return paramsets.from_mapping(ImpedanceParams, merged, path)

    @property
    def damping_ratio(self) -> float:
        """``D / (2 sqrt(K M))``: 1 is critically damped, below 1 under-damped."""
        return self.damping_n_s_per_m / (2.0 * np.sqrt(self.stiffness_n_per_m * self.mass_kg))

    def steady_state_m(self, hand_speed_mps: float) -> float:
        """Unlimited steady-state correction ``Kv v / K`` [m] for a constant hand speed."""
        return self.velocity_gain_n_s_per_m * hand_speed_mps / self.stiffness_n_per_m


def discretize(mass, damping, stiffness, dt) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``M x'' + D x' + K x = F``.

    With state ``s = [x, x']`` and the force held constant over a sample,
    ``s[k+1] = Ad s[k] + Bd F[k]``, where ``Ad = expm(A dt)`` and
    ``Bd = integral_0^dt expm(A t) dt B = (Ad - I) A^-1 B``, ``A = [[0, 1], [-K/M, -D/M]]``,
    ``B = [0, 1/M]``. Both come from one matrix exponential of the augmented matrix
    ``[[A, B], [0, 0]] dt`` (Van Loan), which is exact for under-, critically and over-damped
    parameters alike and needs no ``A^-1`` (accurate for tiny ``dt`` too).

    Parameters
    ----------
    mass : float or array_like
        Mass ``M`` [kg], > 0.
    damping : float or array_like
        Damping ``D`` [N s/m], > 0.
    stiffness : float or array_like
        Stiffness ``K`` [N/m], > 0.
    dt : float or array_like
        Sample time [s], > 0. Arrays broadcast together to a batch shape ``S``.

    Returns
    -------
    Ad : ndarray, shape S + (2, 2)
        State transition over one sample.
    Bd : ndarray, shape S + (2,)
        Input vector: response of ``[x, x']`` to a unit force held for one sample.

    Raises
    ------
    ValueError
        If any argument is non-positive or not finite.

    Examples
    --------
    >>> Ad, Bd = discretize(1.9, 12.6, 21.0, 1 / 80)
    >>> Ad.shape, Bd.shape
    ((2, 2), (2,))
    """
    arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (mass, damping, stiffness, dt)))
    for name, value in zip(("mass", "damping", "stiffness", "dt"), arrays):
        bad = ~(np.isfinite(value) & (value > 0.0))
        if np.any(bad):
            raise ValueError(
                f"discretize: {name} must be finite and > 0, got {value[bad].ravel()[0]!r}; "
                "an impedance link needs positive mass, damping and stiffness and a positive sample time"
            )
    m, d, k, t = arrays
    aug = np.zeros(m.shape + (3, 3))
    aug[..., 0, 1] = t
    aug[..., 1, 0] = -k / m * t
    aug[..., 1, 1] = -d / m * t
    aug[..., 1, 2] = t / m
    # Imported here: processes that only describe formations (the simulated world, the CLI)
    # never discretize, and scipy.linalg was 0.5 s of their start (python -X importtime).
    import scipy.linalg

    phi = scipy.linalg.expm(aug)
    return phi[..., :2, :2].copy(), phi[..., :2, 2].copy()


class ImpedanceBank:
    """Many impedance links stepped together on three axes (vectorised).

    The state is ``pos_m`` (the corrections ``x_imp``) and ``vel_mps`` (their rates), both of shape
    ``(n_links, 3)`` [m], [m/s; world]. Each :meth:`step` applies one sample of the exact model to
    every link and axis, then the limit of eq. (4) without wind-up: where the limit holds the
    position, the velocity component that pushes outward is removed, so the link starts returning
    on the very next sample once the force drops.

    Parameters
    ----------
    params : ImpedanceParams or sequence of ImpedanceParams
        One set shared by all links, or one per link.
    dt_s : float
        Sample time [s] (the controller tick, paper 1/80 s).
    n_links : int, optional
        Number of links when ``params`` is a single set.
    """

    def __init__(self, params: ImpedanceParams | Sequence[ImpedanceParams], dt_s: float,
                 n_links: int | None = None) -> None:
        if isinstance(params, ImpedanceParams):
            if n_links is None:
                raise ValueError("ImpedanceBank: give n_links when all links share one ImpedanceParams")
            per_link = [params] * n_links
        else:
            per_link = list(params)
        if not per_link:
            raise ValueError("ImpedanceBank: needs at least one link")
        self.dt_s = check_positive("dt_s", dt_s)
        self.params: tuple[ImpedanceParams, ...] = tuple(per_link)
        unique = list(dict.fromkeys(self.params))
        index = np.array([unique.index(p) for p in self.params]) if len(unique) > 1 else None
        ad, bd = discretize([p.mass_kg for p in unique], [p.damping_n_s_per_m for p in unique],
                            [p.stiffness_n_per_m for p in unique], self.dt_s)
        gain = np.array([p.velocity_gain_n_s_per_m for p in unique])
        limit = np.array([p.limit_m for p in unique])
        norm = np.array([p.limit_mode == "norm" for p in unique])
        n = len(per_link)
        self.n_links = n
        if index is None:
            # One shared parameter set: one 2x2 product steps every link and axis.
            self._ad, self._ad_links = ad[0], None
            self._bd = bd[0][:, None, None]
            self.velocity_gain = np.full((n, 1), float(gain[0]))
            self._limit = float(limit[0])
            self._norm_links = np.arange(n) if norm[0] else None
            self._axis_mask = None if not norm[0] else False
        else:
            col = index[:, None]
            self._ad, self._ad_links = None, ad[index]
            self._bd = bd[index].T[:, :, None]
            self.velocity_gain = gain[col]
            self._limit = limit[col]
            self._norm_links = np.flatnonzero(norm[index]) if norm.any() else None
            self._axis_mask = ~norm[col] if norm.any() else None
        self.reset()

    @property
    def pos_m(self) -> np.ndarray:
        """Corrections ``x_imp`` [m; world], shape ``(n_links, 3)``."""
        return self._state[0]

    @property
    def vel_mps(self) -> np.ndarray:
        """Rates of the corrections [m/s; world], shape ``(n_links, 3)``."""
        return self._state[1]

    def force_n(self, hand_vel_mps: np.ndarray) -> np.ndarray:
        """External force per link and axis ``Kv * v_hand`` (eq. 3) [N], shape ``(n_links, 3)``.

        ``velocity_gain`` is a column ``(n_links, 1)``, so one product gives every link's force.
        """
        return self.velocity_gain * hand_vel_mps

    def reset(self, pos_m=0.0, vel_mps=0.0) -> None:
        """Set every link's state (default: at rest, ``x_imp = 0``, ``x_imp' = 0``).

        Parameters
        ----------
        pos_m, vel_mps : float or array_like broadcastable to (n_links, 3)
            Corrections [m] and their rates [m/s].
        """
        state = np.empty((2, self.n_links, 3))
        state[0] = pos_m
        state[1] = vel_mps
        if not np.isfinite(state).all():
            raise ValueError("ImpedanceBank.reset: the state must be finite")
        self._state = state
        self.limited = np.zeros((self.n_links, 3), dtype=bool)

    def step(self, force_n) -> np.ndarray:
        """Advance every link by one sample under ``force_n`` held constant.

        Parameters
        ----------
        force_n : array_like, shape (n_links, 3) or (3,)
            Force per link and axis [N]. Non-finite entries count as zero force.

        Returns
        -------
        ndarray, shape (n_links, 3)
            The new corrections ``x_imp`` [m] (a fresh array; the bank never writes into arrays
            it has returned, so a run log may keep them).
        """
        force = np.asarray(force_n, dtype=float)
        if not math.isfinite(float(force.sum())):
            force = np.where(np.isfinite(force), force, 0.0)
        state = self._state
        if self._ad_links is None:
            new = self._ad.dot(state.reshape(2, -1)).reshape(state.shape)
        else:
            new = np.einsum("lij,jlk->ilk", self._ad_links, state)
        new += self._bd * force
        x, v = new[0], new[1]
        limit = self._limit
        if self._axis_mask is False:
            limited = np.zeros(x.shape, dtype=bool)
        elif self._axis_mask is None:
            limited = np.abs(x) > limit
        else:
            limited = (np.abs(x) > limit) & self._axis_mask
        if np.count_nonzero(limited):
            if self._axis_mask is None:
                np.maximum(x, -limit, out=x)
                np.minimum(x, limit, out=x)
            else:
                np.copyto(x, np.clip(x, -limit, limit), where=limited)
            # Anti-wind-up: where the limit holds, drop the velocity that pushes outward.
            np.copyto(v, 0.0, where=limited & (v * x > 0.0))
        if self._norm_links is not None:
            limited = self._limit_norm(x, v, limited)
        self._state, self.limited = new, limited
        return x

    def _limit_norm(self, x: np.ndarray, v: np.ndarray, limited: np.ndarray) -> np.ndarray:
        """Bound the correction vector of norm-limited links in place; return the limited mask."""
        rows = self._norm_links
        limit = self._limit if np.ndim(self._limit) == 0 else self._limit[rows]
        xs = x[rows]
        norm = np.sqrt((xs * xs).sum(axis=1, keepdims=True))
        over = norm > limit
        limited = limited.copy()
        limited[rows] = np.broadcast_to(over, xs.shape)
        if not over.any():
            return limited
        unit = np.divide(xs, norm, out=np.zeros_like(xs), where=norm > 0.0)
        x[rows] = np.where(over, unit * limit, xs)
        vs = v[rows]
        outward = np.maximum((vs * unit).sum(axis=1, keepdims=True), 0.0)
        v[rows] = np.where(over, vs - outward * unit, vs)
        return limited
