"""The impedance model: exact discretisation (any damping), the link bank, the limit without wind-up."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad_vec, solve_ivp

from swarmtouch.controller.impedance import ImpedanceBank, ImpedanceParams, discretize

PAPER = ImpedanceParams()
T = 1.0 / 80.0

positive = st.floats(min_value=0.05, max_value=50.0, allow_nan=False, allow_infinity=False)
sample_time = st.floats(min_value=1e-4, max_value=0.2, allow_nan=False, allow_infinity=False)


def model(m, d, k):
    return np.array([[0.0, 1.0], [-k / m, -d / m]]), np.array([0.0, 1.0 / m])


def reference_zoh(m, d, k, dt):
    """The textbook formulas: Ad = expm(A dt), Bd = (Ad - I) A^-1 B.

    (Ad - I) cancels for small ``K dt^2 / M``, so this Bd is accurate only for well-conditioned
    cases such as the paper's; :func:`integral_zoh` is the reference everywhere.
    """
    a, b = model(m, d, k)
    ad = scipy.linalg.expm(a * dt)
    return ad, np.linalg.solve(a, (ad - np.eye(2)) @ b)


def integral_zoh(m, d, k, dt):
    """Ad = expm(A dt) and Bd = integral_0^dt expm(A s) B ds by adaptive quadrature."""
    a, b = model(m, d, k)
    bd, _err = quad_vec(lambda s: scipy.linalg.expm(a * s) @ b, 0.0, dt, epsrel=1e-13, epsabs=0.0)
    return scipy.linalg.expm(a * dt), bd


def continuous_response(m, d, k, dt, state0, force):
    """The continuous model integrated by solve_ivp (tight tolerances) over one sample."""
    def rhs(_t, s):
        return [s[1], (force - d * s[1] - k * s[0]) / m]
    sol = solve_ivp(rhs, (0.0, dt), state0, method="DOP853", rtol=1e-13, atol=1e-24)
    return sol.y[:, -1]


@settings(max_examples=200, deadline=None)
@given(positive, positive, positive, sample_time)
def test_transition_matches_scipy_expm_for_any_positive_parameters(m, d, k, dt):
    a, _b = model(m, d, k)
    ad_ref = scipy.linalg.expm(a * dt)
    np.testing.assert_allclose(discretize(m, d, k, dt)[0], ad_ref, rtol=1e-9, atol=1e-12 * np.abs(ad_ref).max())


@settings(max_examples=25, deadline=None)
@given(positive, positive, positive, sample_time)
def test_input_vector_matches_the_integral_of_expm_for_any_positive_parameters(m, d, k, dt):
    bd_ref = integral_zoh(m, d, k, dt)[1]
    np.testing.assert_allclose(discretize(m, d, k, dt)[1], bd_ref, rtol=1e-9, atol=1e-12 * np.abs(bd_ref).max())


@settings(max_examples=25, deadline=None)
@given(positive, positive, positive, sample_time)
def test_discretize_matches_solve_ivp_of_the_continuous_model(m, d, k, dt):
    ad, bd = discretize(m, d, k, dt)
    columns = [continuous_response(m, d, k, dt, e, 0.0) for e in ([1.0, 0.0], [0.0, 1.0])]
    ad_ivp = np.column_stack(columns)
    bd_ivp = continuous_response(m, d, k, dt, [0.0, 0.0], 1.0)
    np.testing.assert_allclose(ad, ad_ivp, rtol=1e-9, atol=1e-9 * np.abs(ad_ivp).max())
    np.testing.assert_allclose(bd, bd_ivp, rtol=1e-9, atol=1e-9 * np.abs(bd_ivp).max())


@pytest.mark.parametrize("zeta", [0.05, 0.997, 1.0, 1.0 + 1e-9, 8.0])
def test_discretize_is_exact_under_critical_and_over_damped(zeta):
    m, k = 1.9, 21.0
    d = 2.0 * zeta * math.sqrt(k * m)
    ad, bd = discretize(m, d, k, T)
    ad_ref, bd_ref = reference_zoh(m, d, k, T)
    np.testing.assert_allclose(ad, ad_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(bd, bd_ref, rtol=1e-9, atol=1e-15)


def test_discretize_equals_the_corrected_closed_form_for_repeated_eigenvalues():
    # Brief errata: lambda = -D/2M is real, equal and negative; bottom row [b T, 1 - lambda T + a T].
    m, k = 2.0, 18.0
    d = 2.0 * math.sqrt(k * m)
    a, b, lam = -d / m, -k / m, -d / (2.0 * m)
    closed = math.exp(lam * T) * np.array([[1.0 - lam * T, T], [b * T, 1.0 - lam * T + a * T]])
    np.testing.assert_allclose(discretize(m, d, k, T)[0], closed, rtol=1e-12)


@settings(max_examples=100, deadline=None)
@given(positive, positive, positive, sample_time)
def test_input_vector_is_the_integral_of_the_transition(m, d, k, dt):
    ad, bd = discretize(m, d, k, dt)
    # Bd = integral of expm(A t) B: its position entry is (1 - Ad00) / K, its rate entry Ad01 / M
    # (1 - Ad00 cancels in floating point, hence the absolute tolerance of a few ulps of 1 / K).
    assert bd[1] == pytest.approx(ad[0, 1] / m, rel=1e-9)
    assert abs(bd[0] - (1.0 - ad[0, 0]) / k) <= 8 * np.finfo(float).eps * (1.0 + abs(ad[0, 0])) / k


@settings(max_examples=100, deadline=None)
@given(positive, positive, positive, sample_time, st.floats(-100, 100))
def test_steady_state_is_force_over_stiffness(m, d, k, dt, force):
    ad, bd = discretize(m, d, k, dt)
    steady = np.linalg.solve(np.eye(2) - ad, bd * force)
    assert steady[0] == pytest.approx(force / k, rel=1e-7, abs=1e-12)
    assert steady[1] == pytest.approx(0.0, abs=1e-9 * (1 + abs(force / k)))


def test_paper_parameters_reproduce_the_brief_reference_numbers():
    # F = Kv * 1 m/s = -7 N from rest, exact ZOH at T = 1/80 s, no limit.
    bank = ImpedanceBank(ImpedanceParams(limit_m=10.0), T, n_links=1)
    force = bank.force_n(np.array([1.0, 0.0, 0.0]))
    assert force[0, 0] == -7.0
    seen = {}
    for k in range(1, 1601):
        bank.step(force)
        if k in (40, 80, 160, 1600):
            seen[k] = bank.pos_m[0, 0]
    assert seen[40] == pytest.approx(-0.165238, abs=5e-7)
    assert seen[80] == pytest.approx(-0.281843, abs=5e-7)
    assert seen[160] == pytest.approx(-0.330142, abs=5e-7)
    assert seen[1600] == pytest.approx(-1.0 / 3.0, abs=1e-9)
    assert PAPER.steady_state_m(1.0) == pytest.approx(-1.0 / 3.0)
    assert PAPER.damping_ratio == pytest.approx(0.9974, abs=1e-4)


@pytest.mark.parametrize("arg", ["mass", "damping", "stiffness", "dt"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_discretize_rejects_non_positive_or_non_finite_arguments(arg, bad):
    kwargs = dict(mass=1.9, damping=12.6, stiffness=21.0, dt=T)
    kwargs[arg] = bad
    with pytest.raises(ValueError, match=f"{arg} must be finite and > 0"):
        discretize(**kwargs)


def test_discretize_vectorises_over_parameter_arrays():
    masses = np.array([0.5, 1.9, 3.0])
    ad, bd = discretize(masses, 12.6, [5.0, 21.0, 80.0], T)
    assert ad.shape == (3, 2, 2) and bd.shape == (3, 2)
    for i, (m, k) in enumerate(zip(masses, [5.0, 21.0, 80.0])):
        ad_one, bd_one = discretize(m, 12.6, k, T)
        np.testing.assert_array_equal(ad[i], ad_one)
        np.testing.assert_array_equal(bd[i], bd_one)


def test_bank_steps_every_link_and_axis_like_the_scalar_recursion():
    params = [PAPER, ImpedanceParams(mass_kg=1.0, stiffness_n_per_m=40.0, limit_m=5.0), PAPER]
    bank = ImpedanceBank(params, T)
    rng = np.random.default_rng(3)
    state = np.zeros((3, 3, 2))
    for _ in range(50):
        force = rng.uniform(-2.0, 2.0, (3, 3))
        bank.step(force)
        for link, p in enumerate(params):
            ad, bd = discretize(p.mass_kg, p.damping_n_s_per_m, p.stiffness_n_per_m, T)
            for axis in range(3):
                state[link, axis] = ad @ state[link, axis] + bd * force[link, axis]
    np.testing.assert_allclose(bank.pos_m, state[..., 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(bank.vel_mps, state[..., 1], rtol=1e-12, atol=1e-15)


forces = st.lists(st.tuples(*[st.floats(-1e4, 1e4, allow_nan=False)] * 3), min_size=1, max_size=120)


@settings(max_examples=80, deadline=None)
@given(forces, positive, positive, positive, st.floats(0.01, 1.0), st.sampled_from(["axis", "norm"]))
def test_limit_holds_for_any_force_sequence(sequence, m, d, k, limit, mode):
    params = ImpedanceParams(mass_kg=m, damping_n_s_per_m=d, stiffness_n_per_m=k, limit_m=limit, limit_mode=mode)
    bank = ImpedanceBank(params, T, n_links=2)
    for force in sequence:
        x = bank.step(np.array(force))
        if mode == "axis":
            assert np.abs(x).max() <= limit * (1 + 1e-12)
        else:
            assert np.linalg.norm(x, axis=1).max() <= limit * (1 + 1e-12)
        assert np.isfinite(bank.vel_mps).all()


@settings(max_examples=40, deadline=None)
@given(positive, positive, positive, st.floats(0.01, 1.0), st.floats(2.0, 1e3), st.sampled_from(["axis", "norm"]))
def test_limited_link_returns_at_once_and_never_overshoots_past_the_limit(m, d, k, limit, push, mode):
    params = ImpedanceParams(mass_kg=m, damping_n_s_per_m=d, stiffness_n_per_m=k, limit_m=limit, limit_mode=mode)
    bank = ImpedanceBank(params, T, n_links=1)
    # Push hard enough that spring, damper and mass all let the link reach the limit in < 1 s.
    force = np.array([push * limit * (k + d / 0.5 + m / 0.05), 0.0, 0.0])
    for _ in range(400):
        bank.step(force)
        if bank.limited.any():
            break
    assert bank.limited[0, 0]
    assert bank.pos_m[0, 0] == pytest.approx(limit)
    assert bank.vel_mps[0, 0] <= 0.0, "no velocity may keep pushing outward while the limit holds"
    # Force gone: the link leaves the limit on the very next sample and does not reach it again
    # (within 3 s).
    for step in range(240):
        x = bank.step(np.zeros(3))[0, 0]
        assert not bank.limited.any(), f"limit reached again {step} samples after the force stopped"
        if step == 0:
            assert x < limit
        assert abs(x) < limit


def test_paper_link_relaxes_to_rest_without_overshoot():
    bank = ImpedanceBank(PAPER, T, n_links=1)
    for _ in range(200):
        bank.step(np.array([-20.0, 0.0, 0.0]))
    assert bank.pos_m[0, 0] == pytest.approx(-0.25)
    trace = [bank.step(np.zeros(3))[0, 0] for _ in range(800)]
    assert all(b >= a for a, b in zip(trace, trace[1:])), "returns monotonically"
    assert max(trace) <= 1e-6, "damping ratio 0.997: no visible overshoot past rest"
    assert abs(trace[-1]) < 1e-6


def test_without_anti_windup_the_return_would_be_delayed():
    # The counterfactual, computed by hand: clamping the position but keeping the velocity state.
    ad, bd = discretize(1.9, 12.6, 21.0, T)
    state = np.zeros(2)
    for _ in range(200):
        state = ad @ state + bd * -20.0
        state[0] = max(state[0], -0.25)
    stuck = 0
    while True:
        state = ad @ state
        if state[0] > -0.25:
            break
        state[0] = -0.25
        stuck += 1
    assert stuck > 0, "a wound-up velocity holds the link at the limit after the force stops"
    bank = ImpedanceBank(PAPER, T, n_links=1)
    for _ in range(200):
        bank.step(np.array([-20.0, 0.0, 0.0]))
    assert bank.step(np.zeros(3))[0, 0] > -0.25


def test_norm_limit_bounds_the_correction_vector_and_keeps_its_direction():
    bank = ImpedanceBank(ImpedanceParams(limit_mode="norm"), T, n_links=1)
    for _ in range(300):
        x = bank.step(np.array([-10.0, -10.0, 0.0]))
    assert np.linalg.norm(x[0]) == pytest.approx(0.25)
    assert x[0, 0] == pytest.approx(x[0, 1])
    axis_bank = ImpedanceBank(PAPER, T, n_links=1)
    for _ in range(300):
        y = axis_bank.step(np.array([-10.0, -10.0, 0.0]))
    assert np.linalg.norm(y[0]) == pytest.approx(0.25 * math.sqrt(2.0)), "per-axis limit allows the diagonal"


def test_mixed_limit_modes_in_one_bank():
    bank = ImpedanceBank([PAPER, ImpedanceParams(limit_mode="norm")], T)
    for _ in range(300):
        x = bank.step(np.array([-10.0, -10.0, 0.0]))
    assert np.abs(x[0]).max() == pytest.approx(0.25)
    assert np.linalg.norm(x[1]) == pytest.approx(0.25)


def test_non_finite_force_counts_as_zero_and_keeps_the_state_finite():
    bank = ImpedanceBank(PAPER, T, n_links=2)
    bank.step(np.array([[math.nan, 1.0, 0.0], [math.inf, -math.inf, 2.0]]))
    assert np.isfinite(bank.pos_m).all()
    assert bank.pos_m[0, 0] == 0.0 and bank.pos_m[0, 1] > 0.0


def test_returned_corrections_are_never_written_afterwards():
    bank = ImpedanceBank(PAPER, T, n_links=1)
    kept = bank.step(np.array([-50.0, 0.0, 0.0]))
    snapshot = kept.copy()
    for _ in range(100):
        bank.step(np.array([-50.0, 0.0, 0.0]))
    np.testing.assert_array_equal(kept, snapshot)


def test_reset_sets_the_state_and_rejects_non_finite_values():
    bank = ImpedanceBank(PAPER, T, n_links=2)
    bank.reset(pos_m=[0.1, 0.0, 0.0], vel_mps=0.0)
    assert bank.pos_m[1, 0] == 0.1
    with pytest.raises(ValueError, match="finite"):
        bank.reset(pos_m=math.nan)


@pytest.mark.parametrize("field, value, message", [
    ("mass_kg", 0.0, "mass_kg: must be > 0"),
    ("damping_n_s_per_m", -1.0, "damping_n_s_per_m: must be > 0"),
    ("stiffness_n_per_m", math.inf, "stiffness_n_per_m: must be a finite number"),
    ("limit_m", 0.0, "limit_m: must be > 0"),
    ("limit_mode", "box", "limit_mode: must be one of 'axis', 'norm'"),
])
def test_impedance_params_reject_bad_values_naming_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        ImpedanceParams(**{field: value})
