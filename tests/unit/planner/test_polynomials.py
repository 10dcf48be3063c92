"""Quintic / quartic lattice polynomials: boundary conditions, jerk integral, horizon extension.

Checked against independent math: numpy.polynomial evaluation and derivatives of the returned
coefficients, dense linear solves of the boundary-value systems, and numerical quadrature.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as npoly
from scipy.integrate import quad

from services.planner.core.polynomials import evaluate, jerk_integral, quartic, quintic

RTOL = 1e-9


def derivs(c: np.ndarray, t) -> np.ndarray:
    """x, x', x'', x''' of the low-order-first coefficients c (6,) at t, via numpy.polynomial."""
    return np.array([npoly.polyval(t, npoly.polyder(c, m)) if m else npoly.polyval(t, c) for m in range(4)])


def scale(c: np.ndarray, t: float, m: int) -> float:
    """Size of the terms that sum to the m-th derivative at t: bounds the rounding error honestly."""
    dc = npoly.polyder(c, m) if m else c
    return float(np.sum(np.abs(dc) * np.abs(t) ** np.arange(dc.size))) + 1.0


def random_boundary(rng: np.random.Generator, n: int):
    x0 = rng.uniform(-200.0, 200.0, n)
    v0 = rng.uniform(-30.0, 30.0, n)
    a0 = rng.uniform(-8.0, 8.0, n)
    xT = x0 + rng.uniform(-300.0, 300.0, n)
    vT = rng.uniform(-30.0, 30.0, n)
    aT = rng.uniform(-8.0, 8.0, n)
    T = rng.uniform(0.3, 12.0, n)
    return x0, v0, a0, xT, vT, aT, T


# --------------------------------------------------------------------------- quintic
def test_quintic_smoothstep_closed_form():
    # 0 -> 1 in unit time at rest: the classic minimum-jerk 10 t^3 - 15 t^4 + 6 t^5.
    c = quintic(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
    np.testing.assert_allclose(c, [0, 0, 0, 10, -15, 6], rtol=0, atol=1e-12)
    # The same scaled to distance D in time T: x(t) = D (10 u^3 - 15 u^4 + 6 u^5), u = t / T.
    D, T = 7.0, 2.5
    c = quintic(0.0, 0.0, 0.0, D, 0.0, 0.0, T)
    np.testing.assert_allclose(c[3:], [10 * D / T**3, -15 * D / T**4, 6 * D / T**5], rtol=1e-13)


def test_quintic_boundary_conditions_random_batch():
    rng = np.random.default_rng(1)
    x0, v0, a0, xT, vT, aT, T = random_boundary(rng, 500)
    c = quintic(x0, v0, a0, xT, vT, aT, T)
    assert c.shape == (500, 6)
    for i in range(500):
        at0 = derivs(c[i], 0.0)[:3]
        atT = derivs(c[i], T[i])[:3]
        np.testing.assert_allclose(at0, [x0[i], v0[i], a0[i]], rtol=0, atol=1e-12 * (1 + abs(x0[i])))
        for m, want in enumerate((xT[i], vT[i], aT[i])):
            assert abs(atT[m] - want) <= RTOL * scale(c[i], T[i], m), (i, m, atT[m], want)


def test_quintic_matches_linear_solve_of_boundary_system():
    """Coefficients equal the solution of the 6 x 6 boundary-value system (independent solve)."""
    rng = np.random.default_rng(2)
    x0, v0, a0, xT, vT, aT, T = random_boundary(rng, 50)
    c = quintic(x0, v0, a0, xT, vT, aT, T)
    for i in range(50):
        t = T[i]
        A = np.array(
            [
                [1, 0, 0, 0, 0, 0],
                [0, 1, 0, 0, 0, 0],
                [0, 0, 2, 0, 0, 0],
                [1, t, t**2, t**3, t**4, t**5],
                [0, 1, 2 * t, 3 * t**2, 4 * t**3, 5 * t**4],
                [0, 0, 2, 6 * t, 12 * t**2, 20 * t**3],
            ]
        )
        want = np.linalg.solve(A, [x0[i], v0[i], a0[i], xT[i], vT[i], aT[i]])
        np.testing.assert_allclose(c[i], want, rtol=1e-8, atol=1e-10 * np.max(np.abs(want)))


def test_quintic_broadcasts_over_grids():
    # Terminal offsets (B, 1) against horizons (1, H): one polynomial per pair.
    d_T = np.array([-3.0, -1.0, 0.0, 2.0])[:, None]
    Ts = np.array([4.0, 4.5, 5.0])[None, :]
    c = quintic(0.5, 0.2, -0.1, d_T, 0.0, 0.0, Ts)
    assert c.shape == (4, 3, 6)
    for b in range(4):
        for h in range(3):
            np.testing.assert_allclose(
                derivs(c[b, h], Ts[0, h])[:3], [d_T[b, 0], 0.0, 0.0], rtol=0, atol=1e-11 * scale(c[b, h], 5.0, 0)
            )
            np.testing.assert_allclose(c[b, h], quintic(0.5, 0.2, -0.1, d_T[b, 0], 0.0, 0.0, Ts[0, h]), rtol=1e-15)


@settings(max_examples=200, deadline=None)
@given(
    x0=st.floats(-1e3, 1e3),
    v0=st.floats(-40, 40),
    a0=st.floats(-10, 10),
    dx=st.floats(-1e3, 1e3),
    vT=st.floats(-40, 40),
    aT=st.floats(-10, 10),
    T=st.floats(0.1, 20.0),
)
def test_quintic_boundary_property(x0, v0, a0, dx, vT, aT, T):
    xT = x0 + dx
    c = quintic(x0, v0, a0, xT, vT, aT, T)
    at0, atT = derivs(c, 0.0), derivs(c, T)
    assert at0[0] == x0 and at0[1] == v0 and abs(at0[2] - a0) <= 1e-15 * (1 + abs(a0))
    for m, want in enumerate((xT, vT, aT)):
        assert abs(atT[m] - want) <= RTOL * scale(c, T, m)


# --------------------------------------------------------------------------- quartic
def test_quartic_boundary_conditions_random_batch():
    rng = np.random.default_rng(3)
    x0, v0, a0, _, vT, aT, T = random_boundary(rng, 500)
    c = quartic(x0, v0, a0, vT, aT, T)
    assert c.shape == (500, 6)
    assert np.all(c[:, 5] == 0.0)
    for i in range(500):
        at0 = derivs(c[i], 0.0)[:3]
        atT = derivs(c[i], T[i])
        np.testing.assert_allclose(at0, [x0[i], v0[i], a0[i]], rtol=0, atol=1e-12 * (1 + abs(x0[i])))
        assert abs(atT[1] - vT[i]) <= RTOL * scale(c[i], T[i], 1)
        assert abs(atT[2] - aT[i]) <= RTOL * scale(c[i], T[i], 2)


def test_quartic_matches_linear_solve_and_known_case():
    # Constant acceleration already satisfies v(T) = v0 + a0 T, a(T) = a0: no cubic/quartic term.
    c = quartic(1.0, 2.0, 0.6, 2.0 + 0.6 * 3.0, 0.6, 3.0)
    np.testing.assert_allclose(c, [1.0, 2.0, 0.3, 0.0, 0.0, 0.0], atol=1e-14)
    rng = np.random.default_rng(4)
    x0, v0, a0, _, vT, aT, T = random_boundary(rng, 50)
    c = quartic(x0, v0, a0, vT, aT, T)
    for i in range(50):
        t = T[i]
        A = np.array(
            [
                [1, 0, 0, 0, 0],
                [0, 1, 0, 0, 0],
                [0, 0, 2, 0, 0],
                [0, 1, 2 * t, 3 * t**2, 4 * t**3],
                [0, 0, 2, 6 * t, 12 * t**2],
            ]
        )
        want = np.linalg.solve(A, [x0[i], v0[i], a0[i], vT[i], aT[i]])
        np.testing.assert_allclose(c[i, :5], want, rtol=1e-8, atol=1e-10 * np.max(np.abs(want)))


# --------------------------------------------------------------------------- jerk integral
def numeric_jerk(c: np.ndarray, T: float) -> float:
    j = npoly.polyder(c, 3)
    val, err = quad(lambda t: npoly.polyval(t, j) ** 2, 0.0, T, epsabs=0.0, epsrel=1e-12, limit=200)
    assert err <= 1e-10 * max(abs(val), 1e-300)
    return val


def test_jerk_integral_of_arbitrary_coefficients_matches_quadrature():
    rng = np.random.default_rng(5)
    c = rng.normal(size=(200, 6)) * np.array([10, 5, 2, 1, 0.3, 0.05])
    T = rng.uniform(0.2, 10.0, 200)
    J = jerk_integral(c, T)
    assert J.shape == (200,)
    for i in range(200):
        want = numeric_jerk(c[i], T[i])
        assert abs(J[i] - want) <= 1e-7 * want, (i, J[i], want)


def test_jerk_integral_of_lattice_polynomials_matches_quadrature():
    rng = np.random.default_rng(6)
    x0, v0, a0, xT, vT, aT, T = random_boundary(rng, 100)
    for c in (quintic(x0, v0, a0, xT, vT, aT, T), quartic(x0, v0, a0, vT, aT, T)):
        J = jerk_integral(c, T)
        for i in range(100):
            want = numeric_jerk(c[i], T[i])
            assert abs(J[i] - want) <= 1e-7 * want + 1e-12, (i, J[i], want)


def test_jerk_integral_known_values():
    # Minimum-jerk 0 -> D in T: x''' = D/T^3 (60 - 360 u + 360 u^2), integral of its square = 720 D^2 / T^5.
    D, T = 3.0, 2.0
    np.testing.assert_allclose(jerk_integral(quintic(0.0, 0.0, 0.0, D, 0.0, 0.0, T), T), 720 * D**2 / T**5, rtol=1e-12)
    # A pure cubic: x''' = 6 c3 constant.
    np.testing.assert_allclose(jerk_integral(np.array([0, 0, 0, 2.0, 0, 0]), 3.0), 144.0 * 3.0, rtol=1e-14)
    # Jerk-free motion costs nothing.
    assert jerk_integral(np.array([1.0, 2.0, 3.0, 0, 0, 0]), 5.0) == 0.0


def test_jerk_integral_broadcasts_over_leading_axes():
    rng = np.random.default_rng(7)
    c = rng.normal(size=(3, 4, 6))
    T = rng.uniform(1, 5, size=(3, 4))
    J = jerk_integral(c, T)
    assert J.shape == (3, 4)
    for i in range(3):
        for k in range(4):
            np.testing.assert_allclose(J[i, k], numeric_jerk(c[i, k], T[i, k]), rtol=1e-7)


# --------------------------------------------------------------------------- evaluate
def test_evaluate_matches_polyval_inside_and_extends_at_constant_velocity():
    rng = np.random.default_rng(8)
    x0, v0, a0, xT, vT, aT, T = random_boundary(rng, 40)
    c = quintic(x0, v0, a0, xT, vT, aT, T)
    t = np.linspace(0.0, 14.0, 281)  # past every T (<= 12)
    pos, vel, acc, jerk = evaluate(c, T, t)
    assert pos.shape == vel.shape == acc.shape == jerk.shape == (40, 281)
    for i in range(40):
        inside = t <= T[i]
        beyond = ~inside
        # Inside: the polynomial itself, np.polyval (highest power first) of the same coefficients.
        hi_first = c[i, ::-1]
        for m, got in enumerate((pos, vel, acc, jerk)):
            want = np.polyval(np.polyder(hi_first, m) if m else hi_first, t[inside])
            tol = 1e-12 * scale(c[i], T[i], m)
            np.testing.assert_allclose(got[i, inside], want, rtol=0, atol=tol)
        # Beyond: x(T) + x'(T) (t - T), x' = x'(T), x'' = x''' = 0.
        xT_i, vT_i = derivs(c[i], T[i])[:2]
        np.testing.assert_allclose(
            pos[i, beyond], xT_i + vT_i * (t[beyond] - T[i]), rtol=0, atol=1e-11 * scale(c[i], T[i], 0)
        )
        np.testing.assert_allclose(vel[i, beyond], vT_i, rtol=0, atol=1e-11 * scale(c[i], T[i], 1))
        assert np.all(acc[i, beyond] == 0.0)
        assert np.all(jerk[i, beyond] == 0.0)
        # Beyond T the terminal conditions of the lattice hold (vT) and position is continuous.
        np.testing.assert_allclose(vel[i, beyond], vT[i], rtol=0, atol=1e-9 * scale(c[i], T[i], 1))


def test_evaluate_extension_is_continuous_at_horizon():
    c = quintic(0.0, 10.0, 0.0, 60.0, 15.0, 0.0, 4.0)[None, :]
    eps = 1e-7
    t = np.array([4.0 - eps, 4.0, 4.0 + eps])
    pos, vel, _, _ = evaluate(c, np.array([4.0]), t)
    assert pos[0, 1] == pytest.approx(60.0, abs=1e-10)
    assert vel[0, 1] == pytest.approx(15.0, abs=1e-10)
    np.testing.assert_allclose(np.diff(pos[0]), 15.0 * eps, rtol=1e-5)


def test_evaluate_quartic_extension_and_per_polynomial_horizons():
    T = np.array([1.0, 2.0, 3.0])
    c = quartic(0.0, 5.0, 1.0, np.array([6.0, 8.0, 5.0]), 0.0, T)
    t = np.arange(0, 41) * 0.1
    pos, vel, acc, _ = evaluate(c, T, t)
    for i, Ti in enumerate(T):
        k = round(Ti / 0.1)
        # Each row switches to the extension at its own T, not a shared one.
        assert np.all(acc[i, k + 1 :] == 0.0) and np.any(acc[i, : k + 1] != 0.0)
        np.testing.assert_allclose(vel[i, k:], [6.0, 8.0, 5.0][i], atol=1e-9)
        np.testing.assert_allclose(np.diff(pos[i, k:]), [6.0, 8.0, 5.0][i] * 0.1, atol=1e-9)
