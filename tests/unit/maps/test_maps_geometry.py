"""planView primitives against closed forms and direct evaluation (OpenDRIVE 1.6 section 7)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid, quad

from paas.maps.geometry import Arc, Line, ParamPoly3, Poly3, ReferenceLine, Spiral, wrap_angle


def test_line_moves_along_heading():
    line = Line(s=0.0, x=1.0, y=2.0, hdg=0.3, length=10.0)
    ds = np.linspace(0, 10, 11)
    x, y, hdg, k = line.evaluate(ds)
    np.testing.assert_allclose(x, 1.0 + ds * math.cos(0.3))
    np.testing.assert_allclose(y, 2.0 + ds * math.sin(0.3))
    np.testing.assert_allclose(hdg, 0.3)
    np.testing.assert_allclose(k, 0.0)


@pytest.mark.parametrize("curvature", [0.05, -0.2, 1.0])
def test_arc_points_lie_on_circle_of_radius_one_over_k(curvature):
    x0, y0, h0 = 10.0, -5.0, 2.0
    arc = Arc(s=0.0, x=x0, y=y0, hdg=h0, length=20.0, curvature=curvature)
    ds = np.linspace(0, 20, 41)
    x, y, hdg, k = arc.evaluate(ds)
    r = 1.0 / curvature
    cx, cy = x0 - r * math.sin(h0), y0 + r * math.cos(h0)  # centre on the left for k > 0
    np.testing.assert_allclose(np.hypot(x - cx, y - cy), abs(r), atol=1e-9)
    np.testing.assert_allclose(wrap_angle(hdg - (h0 + curvature * ds)), 0.0, atol=1e-12)
    np.testing.assert_allclose(k, curvature)


def test_arc_with_zero_curvature_is_a_line():
    x, y, _, _ = Arc(0.0, 0.0, 0.0, 0.5, 5.0, 0.0).evaluate(np.array([0.0, 5.0]))
    np.testing.assert_allclose([x[1], y[1]], [5 * math.cos(0.5), 5 * math.sin(0.5)])


def _integrate_heading(h0, k0, k1, length, ds):
    """Reference solution: integrate (cos, sin) of the closed-form heading numerically."""
    fine = np.linspace(0.0, length, 200_001)
    theta = h0 + k0 * fine + (k1 - k0) * fine**2 / (2 * length)
    x = cumulative_trapezoid(np.cos(theta), fine, initial=0.0)
    y = cumulative_trapezoid(np.sin(theta), fine, initial=0.0)
    return np.interp(ds, fine, x), np.interp(ds, fine, y)


@pytest.mark.parametrize(
    ("k0", "k1"),
    [(0.0, 0.05), (0.0, -0.05), (0.02, 0.1), (-0.1, 0.04), (0.08, -0.08), (0.03, 0.0), (-0.2, -0.01)],
)
def test_spiral_curvature_linear_and_heading_closed_form(k0, k1):
    length, h0 = 40.0, -0.7
    spiral = Spiral(s=3.0, x=5.0, y=6.0, hdg=h0, length=length, curv_start=k0, curv_end=k1)
    ds = np.linspace(0.0, length, 81)
    x, y, hdg, k = spiral.evaluate(ds)
    np.testing.assert_allclose(k, k0 + (k1 - k0) * ds / length, atol=1e-12)
    expected = h0 + k0 * ds + (k1 - k0) * ds**2 / (2 * length)
    np.testing.assert_allclose(wrap_angle(hdg - expected), 0.0, atol=1e-12)
    xr, yr = _integrate_heading(h0, k0, k1, length, ds)
    np.testing.assert_allclose(x - 5.0, xr, atol=1e-6)
    np.testing.assert_allclose(y - 6.0, yr, atol=1e-6)


def test_spiral_with_equal_curvatures_is_an_arc():
    spiral = Spiral(0.0, 0.0, 0.0, 0.4, 30.0, 0.05, 0.05)
    arc = Arc(0.0, 0.0, 0.0, 0.4, 30.0, 0.05)
    ds = np.linspace(0, 30, 7)
    for a, b in zip(spiral.evaluate(ds), arc.evaluate(ds), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_poly3_matches_direct_evaluation_at_arc_length():
    a, b, c, d = 0.0, 0.1, 0.02, -0.001
    poly = Poly3(s=0.0, x=2.0, y=3.0, hdg=0.25, length=30.0, a=a, b=b, c=c, d=d)

    def dv(u):
        return b + 2 * c * u + 3 * d * u * u

    for u in (0.0, 5.0, 12.5, 20.0):
        ds = quad(lambda q: math.sqrt(1 + dv(q) ** 2), 0.0, u)[0]
        x, y, hdg, _ = poly.evaluate(np.array([ds]))
        v = a + b * u + c * u * u + d * u**3
        ch, sh = math.cos(0.25), math.sin(0.25)
        assert x[0] == pytest.approx(2.0 + ch * u - sh * v, abs=1e-4)
        assert y[0] == pytest.approx(3.0 + sh * u + ch * v, abs=1e-4)
        assert hdg[0] == pytest.approx(0.25 + math.atan(dv(u)), abs=1e-4)


@pytest.mark.parametrize("p_range", ["arcLength", "normalized"])
def test_param_poly3_matches_direct_evaluation(p_range):
    length = 25.0
    coeffs = {"au": 0.0, "bu": 1.0, "cu": -0.004, "du": 0.0001, "av": 0.0, "bv": 0.0, "cv": 0.01, "dv": -0.0002}
    if p_range == "normalized":  # the same curve with p in [0, 1]
        coeffs = {k: v * length ** "abcd".index(k[0]) for k, v in coeffs.items()}
    geom = ParamPoly3(0.0, 1.0, -1.0, 1.2, length, **coeffs, p_range=p_range)
    ds = np.linspace(0, length, 11)
    p = ds if p_range == "arcLength" else ds / length
    u = coeffs["au"] + coeffs["bu"] * p + coeffs["cu"] * p**2 + coeffs["du"] * p**3
    v = coeffs["av"] + coeffs["bv"] * p + coeffs["cv"] * p**2 + coeffs["dv"] * p**3
    du = coeffs["bu"] + 2 * coeffs["cu"] * p + 3 * coeffs["du"] * p**2
    dv = coeffs["bv"] + 2 * coeffs["cv"] * p + 3 * coeffs["dv"] * p**2
    x, y, hdg, _ = geom.evaluate(ds)
    np.testing.assert_allclose(x, 1.0 + math.cos(1.2) * u - math.sin(1.2) * v, atol=1e-12)
    np.testing.assert_allclose(y, -1.0 + math.sin(1.2) * u + math.cos(1.2) * v, atol=1e-12)
    np.testing.assert_allclose(wrap_angle(hdg - (1.2 + np.arctan2(dv, du))), 0.0, atol=1e-12)


def test_reference_line_is_vectorised_and_continuous():
    line = Line(0.0, 0.0, 0.0, 0.0, 10.0)
    x1, y1, h1, _ = line.evaluate(np.array([10.0]))
    arc = Arc(10.0, float(x1[0]), float(y1[0]), float(h1[0]), 15.0, 0.1)
    x2, y2, h2, _ = arc.evaluate(np.array([15.0]))
    spiral = Spiral(25.0, float(x2[0]), float(y2[0]), float(h2[0]), 20.0, 0.1, 0.0)
    ref = ReferenceLine((line, arc, spiral))
    assert ref.length == pytest.approx(45.0)
    s = np.linspace(0, 45, 901)
    x, y, hdg, _ = ref.evaluate(s)
    step = np.hypot(np.diff(x), np.diff(y))
    np.testing.assert_allclose(step, 0.05, rtol=1e-3)  # arc-length parameterised, no jumps
    assert np.abs(wrap_angle(np.diff(hdg))).max() < 0.01
    for i in (0, 250, 500, 900):
        assert ref.pose_at(float(s[i])) == pytest.approx((x[i], y[i], hdg[i]))


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle(np.array([0.0, 3 * math.pi, -3 * math.pi / 2])), [0, math.pi, math.pi / 2])


def test_wrap_angle_of_one_number_is_the_array_result_bit_for_bit():
    rng = np.random.default_rng(7)
    values = np.concatenate([rng.uniform(-50.0, 50.0, 2000), [0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 1e-300]])
    arrays = wrap_angle(values)
    singles = np.array([wrap_angle(float(v)) for v in values])
    assert np.array_equal(arrays, singles)
    assert all(isinstance(wrap_angle(float(v)), float) for v in values[:5])
    assert wrap_angle(np.pi) == np.pi and wrap_angle(-np.pi) == np.pi  # (-pi, pi]
