"""Reference line: arc length, heading and curvature against closed-form geometry; Cartesian <-> Frenet
round trips; Frenet -> Cartesian kinematics against finite differences of the produced positions;
projection signs and straight extensions; malformed polylines.
"""

from __future__ import annotations

import numpy as np
import pytest

from services.planner.core.reference_line import (
    CartesianState,
    FrenetState,
    ReferenceLine,
    ReferencePathError,
    lateral_arc_derivatives,
)


def wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


# --------------------------------------------------------------------------- paths
def circle_arc(R: float, angle: float, spacing: float = 1.0, ccw: bool = True):
    """Arc of radius R starting at the origin heading +x, turning left (ccw) or right; centre (0, +-R)."""
    n = max(int(np.ceil(R * angle / spacing)), 2) + 1
    th = np.linspace(0.0, angle, n)
    sign = 1.0 if ccw else -1.0
    return R * np.sin(th), sign * R * (1.0 - np.cos(th))


def sine_wave():
    x = np.arange(0.0, 151.0)
    return x, 6.0 * np.sin(x / 20.0)


def s_curve_tanh():
    x = np.arange(0.0, 161.0)
    return x, 10.0 * np.tanh((x - 80.0) / 20.0)


def s_curve_arcs(R: float = 40.0, angle: float = np.deg2rad(70.0)):
    """Left arc then right arc of the same radius, tangent-continuous (curvature flips at the join)."""
    x1, y1 = circle_arc(R, angle)
    h = angle
    cx, cy = x1[-1] + R * np.sin(h), y1[-1] - R * np.cos(h)  # centre of the right arc: end point - R n(h)
    # Point on the second circle at parameter phi (heading h - phi): centre + R (-sin(h - phi), cos(h - phi)).
    phi = np.linspace(0.0, angle, x1.size)[1:]
    x2 = cx - R * np.sin(h - phi)
    y2 = cy + R * np.cos(h - phi)
    return np.r_[x1, x2], np.r_[y1, y2]


CURVED = {"circle": lambda: circle_arc(40.0, np.pi), "sine": sine_wave, "s_tanh": s_curve_tanh, "s_arcs": s_curve_arcs}


@pytest.fixture(scope="module", params=sorted(CURVED))
def curved(request):
    return request.param, ReferenceLine(*CURVED[request.param]())


def test_s_curve_arcs_helper_is_tangent_continuous():
    x, y = s_curve_arcs()
    h = np.unwrap(np.arctan2(np.diff(y), np.diff(x)))
    assert np.max(np.abs(np.diff(h))) < 0.03  # no corner at the join (1 m chords on R = 40)
    seg = np.hypot(np.diff(x), np.diff(y))
    assert np.all((seg > 0.9) & (seg < 1.1))


# --------------------------------------------------------------------------- geometry
@pytest.mark.parametrize(("R", "angle"), [(10.0, np.pi / 2), (50.0, 2.0), (200.0, 0.5), (35.0, 1.5 * np.pi)])
def test_arc_length_of_circle_arc(R, angle):
    ref = ReferenceLine(*circle_arc(R, angle))
    assert ref.length == pytest.approx(R * angle, rel=1e-4)
    # The input points are on the spline at their arc lengths: R times their polar angle.
    x, y = circle_arc(R, angle)
    np.testing.assert_allclose(ref.input_s, R * (np.arctan2(x, R - y) % (2 * np.pi)), rtol=0, atol=1e-4 * R * angle)


@pytest.mark.parametrize("ccw", [True, False])
def test_heading_and_curvature_on_circle(ccw):
    R, angle = 50.0, 2.0
    ref = ReferenceLine(*circle_arc(R, angle, ccw=ccw))
    sign = 1.0 if ccw else -1.0
    s = np.linspace(15.0, ref.length - 15.0, 400)  # away from the natural-spline end conditions
    for fn in (ref.exact, ref.sample):
        x, y, h, k, _ = fn(s)
        # On the circle, at polar angle s / R, heading +-s / R, curvature +-1 / R.
        np.testing.assert_allclose(np.hypot(x, y - sign * R), R, rtol=0, atol=1e-4)
        np.testing.assert_allclose(wrap(h - sign * s / R), 0.0, atol=1e-4)
        np.testing.assert_allclose(k * R * sign, 1.0, rtol=0, atol=1e-3)
        np.testing.assert_allclose(x, R * np.sin(s / R), atol=1e-4)


def test_heading_and_curvature_on_straight_line():
    th = 0.7
    u = np.linspace(0.0, 60.0, 13)
    ref = ReferenceLine(3.0 + u * np.cos(th), -2.0 + u * np.sin(th))
    assert ref.length == pytest.approx(60.0, rel=1e-12)
    s = np.linspace(-30.0, 90.0, 241)
    for fn in (ref.exact, ref.sample):
        x, y, h, k, dk = fn(s)
        np.testing.assert_allclose(wrap(h - th), 0.0, atol=1e-12)
        np.testing.assert_allclose(k, 0.0, atol=1e-12)
        np.testing.assert_allclose(dk, 0.0, atol=1e-12)
        np.testing.assert_allclose(x, 3.0 + s * np.cos(th), atol=1e-9)
        np.testing.assert_allclose(y, -2.0 + s * np.sin(th), atol=1e-9)


def test_two_point_path_is_a_straight_line():
    ref = ReferenceLine([1.0, 4.0], [2.0, 6.0])
    assert ref.length == pytest.approx(5.0, rel=1e-12)
    th = np.arctan2(4.0, 3.0)
    s = np.linspace(-10.0, 15.0, 101)
    for fn in (ref.exact, ref.sample):
        x, y, h, k, _ = fn(s)
        np.testing.assert_allclose(x, 1.0 + 0.6 * s, atol=1e-9)
        np.testing.assert_allclose(y, 2.0 + 0.8 * s, atol=1e-9)
        np.testing.assert_allclose(h, th, atol=1e-12)
        np.testing.assert_allclose(k, 0.0, atol=1e-12)
    s, d = ref.project([2.5, 0.0], [4.0, 10.0])
    # (2.5, 4) is the midpoint (s = 2.5, d = 0); (0, 10): along = (-1, 8).(0.6, 0.8) = 5.8, left normal (-0.8, 0.6): 5.6.
    np.testing.assert_allclose(s, [2.5, 5.8], atol=1e-9)
    np.testing.assert_allclose(d, [0.0, 5.6], atol=1e-9)


def test_exact_line_is_arc_length_parameterised_and_self_consistent(curved):
    """|dr/ds| = 1, heading = direction of dr/ds, kappa = dheading/ds, dkappa = dkappa/ds (central differences)."""
    _, ref = curved
    h = 1e-4
    s = np.linspace(1.0, ref.length - 1.0, 4001)
    _, _, hd, k, dk = ref.exact(s)
    xp, yp, hp, kp, _ = ref.exact(s + h)
    xm, ym, hm, km, _ = ref.exact(s - h)
    speed = np.hypot(xp - xm, yp - ym) / (2 * h)
    assert np.max(np.abs(speed - 1.0)) < 2e-5  # the s <-> u table is piecewise linear
    np.testing.assert_allclose(wrap(np.arctan2(yp - ym, xp - xm) - hd), 0.0, atol=1e-8)
    np.testing.assert_allclose(wrap(hp - hm) / (2 * h), k, atol=1e-6)
    # The spline's third derivative jumps at the knots: compare dkappa away from them.
    away = np.min(np.abs(s[:, None] - ref.input_s[None, :]), axis=1) > 2 * h
    np.testing.assert_allclose(((kp - km) / (2 * h))[away], dk[away], atol=1e-6)
    assert np.max(np.abs(dk)) > 1e-4  # not vacuous


def test_sample_agrees_with_exact_on_curved_paths(curved):
    _, ref = curved
    s = np.linspace(-20.0, ref.length + 20.0, 3001)
    xe, ye, he, ke, _ = ref.exact(s)
    xt, yt, ht, kt, _ = ref.sample(s)
    assert np.max(np.hypot(xe - xt, ye - yt)) < 1e-4
    assert np.max(np.abs(wrap(he - ht))) < 1e-4
    assert np.max(np.abs(ke - kt)) < 2e-4
    # The table interpolates linearly across the spline's curvature kinks at its knots; elsewhere
    # it is all but exact.
    near = np.min(np.abs(s[:, None] - ref.input_s[None, :]), axis=1) < 1.5 * ref.step
    assert np.max(np.abs(ke - kt)[~near]) < 1e-6


# --------------------------------------------------------------------------- projection
def test_project_sign_left_positive_straight():
    ref = ReferenceLine([0.0, 50.0, 100.0], [0.0, 0.0, 0.0])
    px = np.array([10.0, 10.0, 70.0, 70.0])
    py = np.array([2.0, -3.0, 0.5, -0.25])
    for exact in (True, False):
        s, d = ref.project(px, py, exact=exact)
        np.testing.assert_allclose(s, px, atol=1e-9)
        np.testing.assert_allclose(d, py, atol=1e-9)
    # Reversed direction of travel flips the sign of d.
    rev = ReferenceLine([100.0, 50.0, 0.0], [0.0, 0.0, 0.0])
    s, d = rev.project(px, py)
    np.testing.assert_allclose(s, 100.0 - px, atol=1e-9)
    np.testing.assert_allclose(d, -py, atol=1e-9)


@pytest.mark.parametrize("ccw", [True, False])
def test_project_on_circle_matches_polar_geometry(ccw):
    R, angle = 40.0, 2.5
    ref = ReferenceLine(*circle_arc(R, angle, ccw=ccw))
    sign = 1.0 if ccw else -1.0
    rng = np.random.default_rng(11)
    phi = rng.uniform(0.3, angle - 0.3, 300)
    rho = R + rng.uniform(-5.0, 5.0, 300)
    px, py = rho * np.sin(phi), sign * (R - rho * np.cos(phi))
    for exact, tol in ((True, 1e-4), (False, 1e-3)):
        s, d = ref.project(px, py, exact=exact)  # a batch
        np.testing.assert_allclose(s, R * phi, atol=tol)
        # Left of the direction of travel is towards the centre for a left turn.
        np.testing.assert_allclose(d, sign * (R - rho), atol=tol)
        s4, d4 = ref.project(px[:4], py[:4], exact=exact)  # a few points: same answers
        same = 1e-9 if exact else 1e-6  # the table's Newton stops at 1e-7 steps
        np.testing.assert_allclose(s4, s[:4], atol=same)
        np.testing.assert_allclose(d4, d[:4], atol=same)


def _ends(ref: ReferenceLine):
    x0, y0, h0, _, _ = ref.exact(0.0)
    x1, y1, h1, _, _ = ref.exact(ref.length)
    return (float(x0), float(y0), float(h0)), (float(x1), float(y1), float(h1))


@pytest.mark.parametrize("path", ["straight", "circle", "sine"])
@pytest.mark.parametrize("exact", [True, False])
def test_project_beyond_both_ends_follows_straight_extension(path, exact):
    pts = {"straight": ([0.0, 30.0], [0.0, 0.0]), "circle": circle_arc(40.0, 2.0), "sine": sine_wave()}[path]
    ref = ReferenceLine(*pts)
    (x0, y0, h0), (x1, y1, h1) = _ends(ref)
    # Points given by (distance past the end along the end tangent, offset along the end's left normal).
    before = np.array([[-5.0, 1.5], [-60.0, -2.0], [-150.0, 3.0]])
    after = np.array([[4.0, -1.0], [45.0, 2.5], [150.0, -3.0]])
    px = np.r_[
        x0 + before[:, 0] * np.cos(h0) - before[:, 1] * np.sin(h0),
        x1 + after[:, 0] * np.cos(h1) - after[:, 1] * np.sin(h1),
    ]
    py = np.r_[
        y0 + before[:, 0] * np.sin(h0) + before[:, 1] * np.cos(h0),
        y1 + after[:, 0] * np.sin(h1) + after[:, 1] * np.cos(h1),
    ]
    want_s = np.r_[before[:, 0], ref.length + after[:, 0]]
    want_d = np.r_[before[:, 1], after[:, 1]]
    tol = 1e-6 if exact else 1e-3
    s, d = ref.project(px, py, exact=exact)
    np.testing.assert_allclose(s, want_s, atol=tol)
    np.testing.assert_allclose(d, want_d, atol=tol)
    # The same points one by one and as a large batch (the seed search may differ by batch size).
    for i in range(px.size):
        si, di = ref.project(px[i], py[i], exact=exact)
        np.testing.assert_allclose([si[0], di[0]], [want_s[i], want_d[i]], atol=tol)
    s, d = ref.project(np.tile(px, 3), np.tile(py, 3), exact=exact)
    np.testing.assert_allclose(s, np.tile(want_s, 3), atol=tol)
    np.testing.assert_allclose(d, np.tile(want_d, 3), atol=tol)


@pytest.mark.parametrize("exact", [True, False])
def test_project_far_beyond_the_table_extension(exact):
    ref = ReferenceLine([0.0, 10.0], [0.0, 0.0])
    s, d = ref.project(np.array([300.0, -250.0]), np.array([1.0, -2.0]), exact=exact)
    np.testing.assert_allclose(d, [1.0, -2.0], atol=1e-6)
    np.testing.assert_allclose(s, [300.0, -250.0], atol=1e-3)


def test_project_with_hint_window_agrees_with_plain_projection():
    ref = ReferenceLine(*sine_wave())
    rng = np.random.default_rng(12)
    s_true = rng.uniform(40.0, 60.0, 50)
    d_true = rng.uniform(-3.0, 3.0, 50)
    rx, ry, rh, _, _ = ref.exact(s_true)
    px, py = rx - d_true * np.sin(rh), ry + d_true * np.cos(rh)
    for exact, tol in ((True, 1e-6), (False, 1e-3)):
        s, d = ref.project(px, py, exact=exact, s_hint=50.0, window=30.0)
        np.testing.assert_allclose(s, s_true, atol=tol)
        np.testing.assert_allclose(d, d_true, atol=tol)


def test_project_hint_window_picks_the_hinted_leg_of_a_hairpin():
    # Out along y = 0, a left U-turn of radius 3, back along y = 6.
    xa = np.arange(0.0, 60.0)
    th = np.linspace(-np.pi / 2, np.pi / 2, 20)[1:-1]
    xs = np.r_[xa, 60.0 + 3.0 * np.cos(th), xa[::-1]]
    ys = np.r_[np.zeros(60), 3.0 + 3.0 * np.sin(th), np.full(60, 6.0)]
    ref = ReferenceLine(xs, ys)
    leg_b = ref.length - 30.0  # arc length of (30, 6) on the way back
    # (30, 4.5) is 1.5 m from the return leg and 4.5 m from the outward one.
    s, d = ref.project(np.array([30.0]), np.array([4.5]))
    np.testing.assert_allclose([s[0], d[0]], [leg_b, 1.5], atol=1e-3)
    for exact in (True, False):
        s, d = ref.project(np.array([30.0]), np.array([4.5]), exact=exact, s_hint=28.0, window=20.0)
        np.testing.assert_allclose([s[0], d[0]], [30.0, 4.5], atol=1e-3)
        s, d = ref.project(np.array([30.0]), np.array([4.5]), exact=exact, s_hint=leg_b + 3.0, window=20.0)
        np.testing.assert_allclose([s[0], d[0]], [leg_b, 1.5], atol=1e-3)


# --------------------------------------------------------------------------- round trips
def random_cartesian(ref: ReferenceLine, rng: np.random.Generator, n: int, d_max: float = 3.0):
    """Random motion states near the polyline, from its own chords (not from the spline)."""
    px, py = ref.table_x, ref.table_y  # only to find the path region; offsets are applied to chords
    inside = (ref.table_s > 5.0) & (ref.table_s < ref.length - 5.0)
    idx = rng.choice(np.flatnonzero(inside), n)
    hx, hy = px[idx + 1] - px[idx - 1], py[idx + 1] - py[idx - 1]
    h = np.arctan2(hy, hx)
    off = rng.uniform(-d_max, d_max, n)
    x = px[idx] - off * np.sin(h) + rng.uniform(-0.05, 0.05, n)
    y = py[idx] + off * np.cos(h) + rng.uniform(-0.05, 0.05, n)
    return CartesianState(
        x=x,
        y=y,
        yaw=wrap(h + rng.uniform(-0.6, 0.6, n)),
        v=rng.uniform(0.5, 30.0, n),
        a=rng.uniform(-4.0, 4.0, n),
        kappa=rng.uniform(-0.1, 0.1, n),
    )


def test_cartesian_frenet_cartesian_round_trip(curved):
    _, ref = curved
    rng = np.random.default_rng(21)
    cs = random_cartesian(ref, rng, 400)
    fs = ref.to_frenet(cs)
    _, _, _, rk, _ = ref.exact(fs.s)
    assert np.all(1.0 - rk * fs.d > 0.5)
    back = ref.to_cartesian(fs, exact=True)
    np.testing.assert_allclose(back.x, cs.x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(back.y, cs.y, rtol=0, atol=1e-6)
    np.testing.assert_allclose(wrap(back.yaw - cs.yaw), 0.0, atol=1e-9)
    np.testing.assert_allclose(back.v, cs.v, rtol=1e-9)
    np.testing.assert_allclose(back.a, cs.a, rtol=0, atol=1e-8)
    np.testing.assert_allclose(back.kappa, cs.kappa, rtol=0, atol=1e-9)
    # The Frenet position is geometric: the point is |d| from the line, perpendicular at s.
    rx, ry, rh, _, _ = ref.exact(fs.s)
    np.testing.assert_allclose(np.hypot(cs.x - rx, cs.y - ry), np.abs(fs.d), atol=1e-6)
    np.testing.assert_allclose((cs.x - rx) * np.cos(rh) + (cs.y - ry) * np.sin(rh), 0.0, atol=1e-6)


def test_cartesian_frenet_round_trip_scalar_state():
    ref = ReferenceLine(*sine_wave())
    cs = CartesianState(x=40.0, y=6.0 * np.sin(2.0) + 1.0, yaw=0.3, v=12.0, a=-0.5, kappa=0.01)
    fs = ref.to_frenet(cs)
    assert all(isinstance(q, float) for q in (fs.s, fs.d, fs.s_dot, fs.s_ddot, fs.d_dot, fs.d_ddot))
    back = ref.to_cartesian(fs, exact=True)
    assert float(back.x) == pytest.approx(40.0, abs=1e-6)
    assert float(back.y) == pytest.approx(cs.y, abs=1e-6)
    assert float(back.yaw) == pytest.approx(0.3, abs=1e-9)
    assert float(back.v) == pytest.approx(12.0, rel=1e-9)
    assert float(back.a) == pytest.approx(-0.5, abs=1e-9)
    assert float(back.kappa) == pytest.approx(0.01, abs=1e-10)


def test_frenet_cartesian_frenet_round_trip(curved):
    _, ref = curved
    rng = np.random.default_rng(22)
    n = 400
    fs = FrenetState(
        s=rng.uniform(5.0, ref.length - 5.0, n),
        s_dot=rng.uniform(0.5, 25.0, n),
        s_ddot=rng.uniform(-3.0, 3.0, n),
        d=rng.uniform(-3.0, 3.0, n),
        d_dot=rng.uniform(-2.0, 2.0, n),
        d_ddot=rng.uniform(-1.0, 1.0, n),
    )
    back = ref.to_frenet(ref.to_cartesian(fs, exact=True))
    for name in ("s", "d", "s_dot", "d_dot"):
        np.testing.assert_allclose(getattr(back, name), getattr(fs, name), rtol=0, atol=1e-6, err_msg=name)
    for name in ("s_ddot", "d_ddot"):
        np.testing.assert_allclose(getattr(back, name), getattr(fs, name), rtol=0, atol=1e-6, err_msg=name)


def test_standstill_heading_and_curvature():
    """At v = 0 the heading is the line's (or where it starts to move); curvature the offset curve's."""
    R = 40.0
    ref = ReferenceLine(*circle_arc(R, 2.0))
    s = np.array([30.0, 30.0, 30.0])
    fs = FrenetState(
        s=s,
        s_dot=np.zeros(3),
        s_ddot=np.array([0.0, 1.0, 0.0]),
        d=np.array([0.0, 2.0, -2.0]),
        d_dot=np.zeros(3),
        d_ddot=np.zeros(3),
    )
    c = ref.to_cartesian(fs, exact=True)
    np.testing.assert_allclose(c.v, 0.0, atol=0)
    np.testing.assert_allclose(wrap(c.yaw - s / R), 0.0, atol=1e-4)
    # A circle offset by d to the left (towards the centre) has radius R - d.
    np.testing.assert_allclose(c.kappa, 1.0 / (R - fs.d), rtol=2e-3)


# --------------------------------------------------------------------------- kinematics by finite differences
def frenet_trajectory(t, s0: float):
    s = s0 + 7.0 * t + 0.5 * t**2 - 0.03 * t**3
    sd = 7.0 + t - 0.09 * t**2
    sdd = 1.0 - 0.18 * t
    d = 1.2 * np.sin(0.9 * t) - 0.4
    dd = 1.08 * np.cos(0.9 * t)
    ddd = -0.972 * np.sin(0.9 * t)
    return FrenetState(s=s, s_dot=sd, s_ddot=sdd, d=d, d_dot=dd, d_ddot=ddd)


def finite_difference_kinematics(x, y, h):
    vx, vy = (x[2:] - x[:-2]) / (2 * h), (y[2:] - y[:-2]) / (2 * h)
    ax, ay = (x[2:] - 2 * x[1:-1] + x[:-2]) / h**2, (y[2:] - 2 * y[1:-1] + y[:-2]) / h**2
    v = np.hypot(vx, vy)
    return v, np.arctan2(vy, vx), (vx * ax + vy * ay) / v, (vx * ay - vy * ax) / v**3


def test_frenet_to_cartesian_kinematics_exact_by_finite_differences(curved):
    name, ref = curved
    h = 0.01
    t = np.arange(0.0, 7.0, h)
    fs = frenet_trajectory(t, 8.0)
    assert fs.s[-1] < ref.length - 5.0
    c = ref.to_cartesian(fs, exact=True)
    v, yaw, a, k = finite_difference_kinematics(c.x, c.y, h)
    mid = slice(1, -1)
    # The cubic spline's dkappa/ds jumps at its knots (the input points), so the tangential
    # acceleration of an offset path jumps there: skip stencils that straddle a knot.
    lo, hi = fs.s[:-2], fs.s[2:]
    knots = ref.input_s
    ok = ~np.any((knots[None, :] >= lo[:, None]) & (knots[None, :] <= hi[:, None]), axis=1)
    assert ok.mean() > 0.7
    assert np.max(np.abs(v - c.v[mid])[ok] / c.v[mid][ok]) < 2e-5, name
    assert np.max(np.abs(wrap(yaw - c.yaw[mid]))[ok]) < 1e-4, name
    assert np.max(np.abs(a - c.a[mid])[ok]) < 1e-3, name
    assert np.max(np.abs(k - c.kappa[mid])[ok]) < 1e-5, name
    # Tangential acceleration is the time derivative of the returned speed.
    dv = (c.v[2:] - c.v[:-2]) / (2 * h)
    assert np.max(np.abs(dv - c.a[mid])[ok]) < 1e-3, name
    # Sanity: the trajectory really curves and accelerates (the checks are not vacuous).
    assert np.max(np.abs(c.kappa)) > 5e-3 and np.max(np.abs(c.a)) > 0.5


def test_frenet_to_cartesian_kinematics_table_by_finite_differences(curved):
    name, ref = curved
    if name == "s_arcs":
        pytest.skip("curvature flips at the join: the 0.1 m table interpolates across the spline's kink")
    h = 0.1  # a stencil spans several 0.1 m table cells (the table is piecewise linear in s)
    t = np.arange(0.0, 7.0, h)
    fs = frenet_trajectory(t, 8.0)
    c = ref.to_cartesian(fs, exact=False)
    v, yaw, a, k = finite_difference_kinematics(c.x, c.y, h)
    mid = slice(1, -1)
    assert np.max(np.abs(v - c.v[mid]) / c.v[mid]) < 1e-3, name
    assert np.max(np.abs(wrap(yaw - c.yaw[mid]))) < 1e-3, name
    assert np.max(np.abs(k - c.kappa[mid])) < 2e-4, name
    assert np.max(np.abs(a - c.a[mid])) < 1e-2, name  # m/s^2, against |a| ~ 1 and v^2 kappa ~ 2


def test_table_to_cartesian_agrees_with_exact(curved):
    name, ref = curved
    t = np.arange(0.0, 7.0, 0.01)
    fs = frenet_trajectory(t, 8.0)
    e = ref.to_cartesian(fs, exact=True)
    tb = ref.to_cartesian(fs, exact=False)
    assert np.max(np.hypot(e.x - tb.x, e.y - tb.y)) < 1e-4
    assert np.max(np.abs(wrap(e.yaw - tb.yaw))) < 1e-4
    # Away from the knots (where the table interpolates the spline's kinks in curvature) the
    # table is within 1e-3 of the exact line for everything.
    near = np.min(np.abs(fs.s[:, None] - ref.input_s[None, :]), axis=1) < 1.5 * ref.step
    far = ~near
    assert np.max(np.abs(e.v - tb.v)[far] / e.v[far]) < 1e-3
    assert np.max(np.abs(e.kappa - tb.kappa)[far]) < 1e-3 * np.max(np.abs(e.kappa))
    assert np.max(np.abs(e.a - tb.a)[far]) < 1e-3
    if name != "s_arcs":
        assert np.max(np.abs(e.v - tb.v) / e.v) < 1e-3
        assert np.max(np.abs(e.kappa - tb.kappa)) < 1e-3


def test_lateral_arc_derivatives_match_chain_rule():
    # d(s) = 0.5 sin(s / 7), s(t) = 3 + 4 t + 0.3 t^2: d' = d_s s', d'' = d_ss s'^2 + d_s s''.
    t = np.linspace(0.0, 3.0, 7)
    s, sd, sdd = 3 + 4 * t + 0.3 * t**2, 4 + 0.6 * t, 0.6 + 0 * t
    d_s, d_ss = 0.5 / 7 * np.cos(s / 7), -0.5 / 49 * np.sin(s / 7)
    got_s, got_ss = lateral_arc_derivatives(sd, sdd, d_s * sd, d_ss * sd**2 + d_s * sdd)
    np.testing.assert_allclose(got_s, d_s, rtol=1e-12)
    np.testing.assert_allclose(got_ss, d_ss, rtol=1e-10)


# --------------------------------------------------------------------------- malformed polylines
@pytest.mark.parametrize(
    ("x", "y"),
    [
        ([], []),
        ([1.0], [2.0]),
        ([0.0, 1.0, 1.0, 2.0], [0.0, 0.0, 0.0, 0.0]),  # duplicate consecutive point
        ([0.0, 1.0, 1.0 + 1e-5, 2.0], [0.0, 0.0, 0.0, 0.0]),  # closer than min_spacing
        ([0.0, 0.0], [5.0, 5.0]),
        ([0.0, np.nan, 2.0], [0.0, 0.0, 0.0]),
        ([0.0, 1.0, 2.0], [0.0, np.inf, 0.0]),
        ([0.0, 1.0, 2.0], [0.0, 1.0]),  # ragged
        ([[0.0, 1.0], [2.0, 3.0]], [[0.0, 1.0], [2.0, 3.0]]),  # not 1-D
    ],
)
def test_malformed_polylines_raise_reference_path_error(x, y):
    with pytest.raises(ReferencePathError):
        ReferenceLine(x, y)


def test_reference_path_error_is_a_value_error():
    assert issubclass(ReferencePathError, ValueError)
