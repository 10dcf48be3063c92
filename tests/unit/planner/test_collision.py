"""Disk models and the staged space-time collision check.

The check is validated against two references written here: an exact separating-axis test of the
oriented rectangles (the disks must never miss a real overlap) and a brute-force loop over every
step and disk pair of the disk model (the staged pruning must be lossless).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.planner import Obstacle, Prediction
from services.planner.core.collision import check, disk_model
from services.planner.core.obstacles import build_tracks

DT = 0.1
KINDS = ("vehicle", "pedestrian", "cyclist", "static")


# --------------------------------------------------------------------------- references
def my_disks(length: float, width: float, n: int, pedestrian: bool = False):
    """Disk offsets and radius by the paper's construction (independent of the module)."""
    if pedestrian:
        return np.zeros(1), 0.5 * np.hypot(length, width)
    offsets = (np.arange(n) - (n - 1) / 2.0) * length / n
    return offsets, np.sqrt(width**2 / 4.0 + (length / (2.0 * n)) ** 2)


def rect_overlap(c1, yaw1, l1, w1, c2, yaw2, l2, w2, eps: float = 1e-9) -> bool:
    """Separating-axis test: True when the two oriented rectangles share interior area."""
    e1 = np.array([[np.cos(yaw1), np.sin(yaw1)], [-np.sin(yaw1), np.cos(yaw1)]])
    e2 = np.array([[np.cos(yaw2), np.sin(yaw2)], [-np.sin(yaw2), np.cos(yaw2)]])
    h1, h2 = np.array([l1 / 2, w1 / 2]), np.array([l2 / 2, w2 / 2])
    dc = np.asarray(c2, float) - np.asarray(c1, float)
    for axis in (*e1, *e2):
        r1 = np.sum(h1 * np.abs(e1 @ axis))
        r2 = np.sum(h2 * np.abs(e2 @ axis))
        if abs(dc @ axis) >= r1 + r2 - eps:
            return False
    return True


def brute_force_gap(ex, ey, eyaw, e_off, e_r, ox, oy, oyaw, o_off, o_r, margin):
    """min over steps and disk pairs of (centre distance - (R_ego + R_obs + margin)); hit iff < 0."""
    gap = np.inf
    for k in range(ex.size):
        ce, se = np.cos(eyaw[k]), np.sin(eyaw[k])
        co, so = np.cos(oyaw[k]), np.sin(oyaw[k])
        for a in e_off:
            for b in o_off:
                dx = (ex[k] + a * ce) - (ox[k] + b * co)
                dy = (ey[k] + a * se) - (oy[k] + b * so)
                gap = min(gap, np.hypot(dx, dy) - (e_r + o_r + margin))
    return gap


# --------------------------------------------------------------------------- scenes
def make_scene(rng: np.random.Generator, N: int, K: int, M: int, spread: float, origin=(0.0, 0.0)):
    """Random ego candidates (N, K) and M obstacles (with predictions or constant velocity)."""
    t = DT * np.arange(K)
    ex = origin[0] + rng.uniform(-spread, spread, (N, 1)) + rng.uniform(-1.0, 6.0, (N, 1)) * t
    ey = origin[1] + rng.uniform(-spread, spread, (N, 1)) + rng.uniform(-2.0, 2.0, (N, 1)) * t
    eyaw = rng.uniform(-np.pi, np.pi, (N, 1)) + rng.uniform(-0.5, 0.5, (N, 1)) * t
    obstacles, poses = [], []
    for i in range(M):
        kind = KINDS[rng.integers(len(KINDS))]
        if kind == "pedestrian":
            length, width = rng.uniform(0.3, 1.0), rng.uniform(0.3, 1.0)
        else:
            length, width = rng.uniform(0.5, 12.0), rng.uniform(0.4, 3.0)
        # Near a random ego pose, so that touching / near-touching configurations are common.
        n0, k0 = rng.integers(N), rng.integers(K)
        x0 = ex[n0, k0] + rng.normal(0.0, 3.0)
        y0 = ey[n0, k0] + rng.normal(0.0, 3.0)
        yaw0 = rng.uniform(-np.pi, np.pi)
        v = rng.uniform(0.0, 8.0)
        if rng.random() < 0.5:
            # Predictions on the grid's dt, yaw given wrapped to (-pi, pi] (build_tracks unwraps).
            px = x0 + rng.uniform(-5, 5) * t + rng.normal(0, 0.05, K).cumsum()
            py = y0 + rng.uniform(-5, 5) * t + rng.normal(0, 0.05, K).cumsum()
            pyaw = np.angle(np.exp(1j * (yaw0 + rng.uniform(-1, 1) * t)))
            preds = [Prediction(probability=1.0, dt=DT, x=px.tolist(), y=py.tolist(), yaw=pyaw.tolist())]
            obstacles.append(
                Obstacle(id=i, kind=kind, x=x0, y=y0, yaw=yaw0, v=v, length=length, width=width, predictions=preds)
            )
            poses.append((px, py, pyaw))
        else:
            obstacles.append(Obstacle(id=i, kind=kind, x=x0, y=y0, yaw=yaw0, v=v, length=length, width=width))
            vv = 0.0 if kind == "static" else v
            poses.append((x0 + vv * np.cos(yaw0) * t, y0 + vv * np.sin(yaw0) * t, np.full(K, yaw0)))
    return t, ex, ey, eyaw, obstacles, poses


scene_params = st.fixed_dictionaries(
    {
        "seed": st.integers(0, 2**32 - 1),
        "N": st.integers(1, 6),
        "K": st.integers(1, 6),
        "M": st.integers(1, 5),
        "spread": st.floats(0.5, 15.0),
        "ego_len": st.floats(1.0, 8.0),
        "ego_wid": st.floats(0.5, 3.0),
        "disks": st.sampled_from([3, 5]),
        "margin": st.sampled_from([0.0, 0.0, 0.1, 0.5, 1.3]),
        "far": st.booleans(),
    }
)


def run_scene(p):
    rng = np.random.default_rng(p["seed"])
    origin = (12_345.6, -54_321.9) if p["far"] else (0.0, 0.0)
    t, ex, ey, eyaw, obstacles, poses = make_scene(rng, p["N"], p["K"], p["M"], p["spread"], origin)
    tracks = build_tracks(obstacles, t, p_min=0.5, disks=p["disks"])
    e_off, e_r = disk_model(p["ego_len"], p["ego_wid"], p["disks"])
    hit = check(ex, ey, eyaw, e_off, float(e_r), tracks, p["margin"])
    return ex, ey, eyaw, obstacles, poses, tracks, hit


# --------------------------------------------------------------------------- disk model
def rectangle_points(length: float, width: float, rng: np.random.Generator, n: int = 400) -> np.ndarray:
    """Corners, edge points and interior points of the l x w box centred at 0, in its own frame."""
    a, b = length / 2.0, width / 2.0
    corners = np.array([[a, b], [a, -b], [-a, b], [-a, -b]])
    u = rng.uniform(-a, a, n)
    w = rng.uniform(-b, b, n)
    edges = np.concatenate(
        [np.c_[u, np.full(n, b)], np.c_[u, np.full(n, -b)], np.c_[np.full(n, a), w], np.c_[np.full(n, -a), w]]
    )
    slices = np.array([[a * f, b * g] for f in np.linspace(-1, 1, 31) for g in (-1.0, 0.0, 1.0)])
    return np.concatenate([corners, edges, np.c_[u, w], slices])


@settings(max_examples=200, deadline=None)
@given(
    length=st.floats(0.1, 30.0),
    width=st.floats(0.1, 6.0),
    n=st.sampled_from([1, 3, 5]),
    seed=st.integers(0, 2**31),
)
def test_disks_cover_the_rectangle(length, width, n, seed):
    off, r = disk_model(length, width, n)
    assert off.shape == (n,)
    pts = rectangle_points(length, width, np.random.default_rng(seed))
    # Every point of the box is in (the closure of) some disk on the box's axis.
    dist = np.hypot(pts[:, None, 0] - off[None, :], pts[:, None, 1])
    slack = dist.min(axis=1) - r
    assert np.all(slack <= 1e-12 * (1.0 + length + width)), slack.max()
    # Tight: the corners lie on the boundary of the end disks (the radius is no larger than needed).
    corner = np.hypot(length / 2 - off.max(), width / 2)
    assert corner == pytest.approx(float(r), rel=1e-12)


@settings(max_examples=100, deadline=None)
@given(length=st.floats(0.1, 30.0), width=st.floats(0.1, 6.0), seed=st.integers(0, 2**31))
def test_pedestrian_disk_covers_the_rectangle(length, width, seed):
    off, r = disk_model(length, width, 3, pedestrian=True)
    assert off.shape == (1,) and off[0] == 0.0
    assert float(r) == pytest.approx(0.5 * np.hypot(length, width), rel=1e-15)
    pts = rectangle_points(length, width, np.random.default_rng(seed))
    assert np.all(np.hypot(pts[:, 0], pts[:, 1]) <= r * (1 + 1e-12))


def test_three_disk_model_matches_the_paper():
    length, width = 4.5, 1.8
    off, r = disk_model(length, width, 3)
    np.testing.assert_allclose(np.sort(off), [-length / 3, 0.0, length / 3], rtol=1e-15, atol=1e-15)
    assert float(r) == pytest.approx(np.sqrt(width**2 / 4 + length**2 / 36), rel=1e-15)
    off5, r5 = disk_model(length, width, 5)
    np.testing.assert_allclose(np.sort(off5), np.array([-2, -1, 0, 1, 2]) * length / 5, atol=1e-15)
    assert float(r5) == pytest.approx(np.sqrt(width**2 / 4 + length**2 / 100), rel=1e-15)
    assert r5 < r


def test_disk_model_vectorised():
    lengths = np.array([[4.5, 2.0], [12.0, 0.8]])
    widths = np.array([[1.8, 1.0], [2.5, 0.6]])
    off, r = disk_model(lengths, widths, 3)
    assert off.shape == (2, 2, 3) and r.shape == (2, 2)
    for i in range(2):
        for j in range(2):
            o, rr = my_disks(lengths[i, j], widths[i, j], 3)
            np.testing.assert_allclose(off[i, j], o, atol=1e-15)
            assert r[i, j] == pytest.approx(rr, rel=1e-15)
    off, r = disk_model(lengths, widths, pedestrian=True)
    assert off.shape == (2, 2, 1) and np.all(off == 0.0)
    np.testing.assert_allclose(r, 0.5 * np.hypot(lengths, widths), rtol=1e-15)


def test_disk_model_rejects_non_positive_count():
    for n in (0, -1):
        with pytest.raises(ValueError):
            disk_model(4.5, 1.8, n)


# --------------------------------------------------------------------------- check: soundness and exactness
@settings(max_examples=200, deadline=None)
@given(p=scene_params.filter(lambda p: p["margin"] == 0.0))
def test_check_never_misses_a_rectangle_overlap(p):
    ex, ey, eyaw, obstacles, poses, _, hit = run_scene(p)
    N, K = ex.shape
    assert hit.shape == (N, len(obstacles)) and hit.dtype == bool
    for m, (ob, (ox, oy, oyaw)) in enumerate(zip(obstacles, poses, strict=True)):
        for n in range(N):
            overlap = any(
                rect_overlap(
                    (ex[n, k], ey[n, k]), eyaw[n, k], p["ego_len"], p["ego_wid"],
                    (ox[k], oy[k]), oyaw[k], ob.length, ob.width,
                )
                for k in range(K)
            )  # fmt: skip
            if overlap:
                assert hit[n, m], (n, m, ob)


@settings(max_examples=200, deadline=None)
@given(p=scene_params)
def test_check_equals_brute_force_disk_test(p):
    ex, ey, eyaw, obstacles, poses, _, hit = run_scene(p)
    e_off, e_r = my_disks(p["ego_len"], p["ego_wid"], p["disks"])
    N = ex.shape[0]
    ambiguous = 0
    for m, (ob, (ox, oy, oyaw)) in enumerate(zip(obstacles, poses, strict=True)):
        o_off, o_r = my_disks(ob.length, ob.width, p["disks"], pedestrian=ob.kind == "pedestrian")
        for n in range(N):
            gap = brute_force_gap(ex[n], ey[n], eyaw[n], e_off, e_r, ox, oy, oyaw, o_off, o_r, p["margin"])
            if abs(gap) < 1e-6:  # within rounding of the boundary: either answer is right
                ambiguous += 1
                continue
            assert hit[n, m] == (gap < 0.0), (n, m, gap, ob)
    assert ambiguous <= 1


def test_check_random_scenes_exercise_hits_and_misses():
    """The property tests above are not vacuous: the scene generator yields both outcomes often."""
    rng = np.random.default_rng(0)
    hits = total = overlaps = 0
    for _ in range(100):
        p = {"seed": int(rng.integers(2**32)), "N": 4, "K": 4, "M": 4, "spread": float(rng.uniform(1, 15)),
             "ego_len": 4.5, "ego_wid": 1.8, "disks": 3, "margin": 0.0, "far": False}  # fmt: skip
        ex, ey, eyaw, obstacles, poses, _, hit = run_scene(p)
        hits += int(hit.sum())
        total += hit.size
        for ob, (ox, oy, oyaw) in zip(obstacles, poses, strict=True):
            overlaps += any(
                rect_overlap((ex[0, k], ey[0, k]), eyaw[0, k], 4.5, 1.8, (ox[k], oy[k]), oyaw[k], ob.length, ob.width)
                for k in range(4)
            )
    assert 0.15 < hits / total < 0.85
    assert overlaps > 20


def test_check_dense_sweep_around_one_obstacle():
    """Every ego pose on a fine grid around a fixed vehicle, all relative headings: equals brute force."""
    xs = np.arange(-9.0, 9.0001, 0.25)
    ys = np.arange(-5.0, 5.0001, 0.25)
    yaws = np.deg2rad(np.arange(0, 180, 15.0))
    gx, gy, gyaw = (a.ravel() for a in np.meshgrid(xs, ys, yaws, indexing="ij"))
    gx, gy = gx + 0.0123, gy - 0.0071  # off the lattice of exact tangencies
    ob = Obstacle(id="o", kind="vehicle", x=0.0, y=0.0, yaw=0.3, length=5.0, width=2.0)
    t = np.zeros(1)
    tracks = build_tracks([ob], t, p_min=0.5, disks=3)
    e_off, e_r = disk_model(4.5, 1.8, 3)
    hit = check(gx[:, None], gy[:, None], gyaw[:, None], e_off, float(e_r), tracks, 0.0)[:, 0]
    o_off, o_r = my_disks(5.0, 2.0, 3)
    e_off2, e_r2 = my_disks(4.5, 1.8, 3)
    # Vectorised brute force over the grid (all 3 x 3 disk pairs).
    ecx = gx[:, None] + e_off2[None, :] * np.cos(gyaw)[:, None]
    ecy = gy[:, None] + e_off2[None, :] * np.sin(gyaw)[:, None]
    ocx, ocy = o_off * np.cos(0.3), o_off * np.sin(0.3)
    dist = np.hypot(ecx[:, :, None] - ocx[None, None, :], ecy[:, :, None] - ocy[None, None, :])
    gap = (dist - (e_r2 + o_r)).reshape(gx.size, -1).min(axis=1)
    clear = np.abs(gap) > 1e-9
    assert clear.mean() > 0.99
    np.testing.assert_array_equal(hit[clear], gap[clear] < 0)
    assert 0.2 < hit.mean() < 0.8
    # And no rectangle overlap anywhere on the grid is missed.
    for i in np.flatnonzero(~hit):
        assert not rect_overlap((gx[i], gy[i]), gyaw[i], 4.5, 1.8, (0.0, 0.0), 0.3, 5.0, 2.0)


def test_check_only_flags_the_colliding_step_pairs():
    """Overlap at one step only (paths cross at different times) is not a hit; same time is."""
    K = 21
    t = DT * np.arange(K)
    # Ego drives +x through the origin at t = 1 s; the obstacle drives +y through the origin.
    ex, ey, eyaw = (-10.0 + 10.0 * t)[None, :], np.zeros((1, K)), np.zeros((1, K))
    same = Obstacle(id=0, kind="vehicle", x=0.0, y=-10.0, yaw=np.pi / 2, v=10.0)
    late = Obstacle(id=1, kind="vehicle", x=0.0, y=-25.0, yaw=np.pi / 2, v=10.0)  # at the origin at t = 2.5 s
    tracks = build_tracks([same, late], t, p_min=0.5, disks=3)
    e_off, e_r = disk_model(4.5, 1.8, 3)
    hit = check(ex, ey, eyaw, e_off, float(e_r), tracks, 0.0)
    np.testing.assert_array_equal(hit, [[True, False]])


def test_margin_inflates_the_disks():
    # Two boxes side by side, 0.5 m gap between the disks' hulls; a margin of 0.6 m makes it a hit.
    e_off, e_r = disk_model(4.5, 1.8, 3)
    gap_y = 2 * float(e_r) + 0.5
    ob = Obstacle(id=0, kind="vehicle", x=0.0, y=gap_y, yaw=0.0, length=4.5, width=1.8)
    tracks = build_tracks([ob], np.zeros(1), p_min=0.5, disks=3)
    args = (np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), e_off, float(e_r), tracks)
    assert not check(*args, margin=0.0)[0, 0]
    assert not check(*args, margin=0.49)[0, 0]
    assert check(*args, margin=0.51)[0, 0]


def test_check_uses_the_given_cos_and_sin():
    rng = np.random.default_rng(3)
    p = {"seed": 7, "N": 30, "K": 8, "M": 5, "spread": 8.0, "ego_len": 4.5, "ego_wid": 1.8, "disks": 3,
         "margin": 0.0, "far": False}  # fmt: skip
    ex, ey, eyaw, _, _, tracks, hit = run_scene(p)
    e_off, e_r = disk_model(4.5, 1.8, 3)
    with_cs = check(ex, ey, eyaw, e_off, float(e_r), tracks, 0.0, np.cos(eyaw), np.sin(eyaw))
    np.testing.assert_array_equal(with_cs, hit)
    # When cos/sin are given they define the heading: a garbage yaw must not matter.
    garbage = rng.uniform(-10, 10, eyaw.shape)
    np.testing.assert_array_equal(
        check(ex, ey, garbage, e_off, float(e_r), tracks, 0.0, np.cos(eyaw), np.sin(eyaw)), hit
    )
    assert hit.any() and not hit.all()


def test_check_empty_inputs():
    t = DT * np.arange(5)
    e_off, e_r = disk_model(4.5, 1.8, 3)
    empty = build_tracks([], t, p_min=0.5, disks=3)
    ex = np.zeros((3, 5))
    assert check(ex, ex, ex, e_off, float(e_r), empty, 0.0).shape == (3, 0)
    tracks = build_tracks([Obstacle(id=0, kind="vehicle", x=0.0, y=0.0, yaw=0.0)], t, p_min=0.5, disks=3)
    none = np.zeros((0, 5))
    assert check(none, none, none, e_off, float(e_r), tracks, 0.0).shape == (0, 1)
    # A far-away obstacle is pruned in stage 1 and reported clear.
    far = build_tracks([Obstacle(id=0, kind="vehicle", x=500.0, y=0.0, yaw=0.0)], t, p_min=0.5, disks=3)
    assert not check(ex, ex, ex, e_off, float(e_r), far, 0.0).any()
    assert check(ex, ex, ex, e_off, float(e_r), tracks, 0.0).all()
