"""build_tracks: obstacle hypotheses resampled onto the plan's time grid."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.planner import Obstacle, Prediction
from services.planner.core.obstacles import build_tracks


def grid(dt: float = 0.1, K: int = 51) -> np.ndarray:
    return dt * np.arange(K)


def lerp_samples(t: np.ndarray, dt: float, values) -> np.ndarray:
    """Piecewise-linear interpolation written out by hand (independent of np.interp)."""
    values = np.asarray(values, dtype=float)
    out = np.empty_like(t)
    for i, ti in enumerate(t):
        j = min(int(np.floor(ti / dt + 1e-12)), values.size - 2)
        f = ti / dt - j
        out[i] = (1 - f) * values[j] + f * values[j + 1]
    return out


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def vehicle(**kw) -> Obstacle:
    base = {"id": "v", "kind": "vehicle", "x": 0.0, "y": 0.0, "yaw": 0.0}
    base.update(kw)
    return Obstacle(**base)


# --------------------------------------------------------------------------- resampling
def test_prediction_with_coarser_dt_is_linearly_interpolated():
    dt_p = 0.25
    px = [0.0, 2.0, 3.0, 7.0, 8.0, 8.5, 10.0, 13.0, 13.5]  # 9 samples: 0 .. 2.0 s
    py = [1.0, 1.5, 1.0, 0.0, -2.0, -2.5, -2.0, -1.0, 0.0]
    pyaw = [0.1, 0.2, 0.0, -0.3, -0.5, -0.2, 0.1, 0.4, 0.3]
    ob = vehicle(predictions=[Prediction(probability=1.0, dt=dt_p, x=px, y=py, yaw=pyaw)])
    t = grid(0.1, 21)  # 0 .. 2.0 s: inside the prediction
    tr = build_tracks([ob], t, p_min=0.3, disks=3)
    assert tr.x.shape == (1, 21)
    np.testing.assert_allclose(tr.x[0], lerp_samples(t, dt_p, px), atol=1e-12)
    np.testing.assert_allclose(tr.y[0], lerp_samples(t, dt_p, py), atol=1e-12)
    np.testing.assert_allclose(tr.yaw[0], lerp_samples(t, dt_p, pyaw), atol=1e-12)
    # A few by hand: t = 0.1 is 0.4 of the way from sample 0 to 1; t = 0.6 is 0.4 from 2 to 3.
    assert tr.x[0, 1] == pytest.approx(0.8)
    assert tr.x[0, 6] == pytest.approx(3.0 + 0.4 * 4.0)
    assert tr.y[0, 6] == pytest.approx(1.0 - 0.4 * 1.0)
    np.testing.assert_allclose(tr.cos_yaw, np.cos(tr.yaw), atol=1e-15)
    np.testing.assert_allclose(tr.sin_yaw, np.sin(tr.yaw), atol=1e-15)


def test_prediction_with_finer_dt_is_subsampled():
    dt_p = 0.05
    tp = dt_p * np.arange(41)
    px, py, pyaw = 3.0 + 2.0 * tp + 0.5 * tp**2, -1.0 + np.sin(tp), 0.2 * tp
    ob = vehicle(predictions=[Prediction(probability=1.0, dt=dt_p, x=px.tolist(), y=py.tolist(), yaw=pyaw.tolist())])
    t = grid(0.1, 21)  # the grid nodes are every other sample
    tr = build_tracks([ob], t, p_min=0.3, disks=3)
    np.testing.assert_allclose(tr.x[0], px[::2], atol=1e-12)
    np.testing.assert_allclose(tr.y[0], py[::2], atol=1e-12)
    np.testing.assert_allclose(tr.yaw[0], pyaw[::2], atol=1e-12)


def test_yaw_is_unwrapped_across_pi():
    # Heading turns left through +-pi: 3.0 -> -3.0 (really 3.0 -> 3.283). Naive interpolation would swing via 0.
    pyaw = [3.0, -3.0, -2.8]
    ob = vehicle(predictions=[Prediction(probability=1.0, dt=0.4, x=[0.0, -1.0, -2.0], y=[0.0, 0.0, 0.0], yaw=pyaw)])
    t = grid(0.1, 9)  # 0 .. 0.8 s, the prediction's span
    tr = build_tracks([ob], t, p_min=0.3, disks=3)
    true_yaw = lerp_samples(t, 0.4, np.unwrap(pyaw))
    np.testing.assert_allclose(wrap(tr.yaw[0] - true_yaw), 0.0, atol=1e-12)
    # Halfway between the first two samples the heading is pi (pointing -x), not 0.
    assert abs(wrap(tr.yaw[0, 2] - np.pi)) < 1e-9
    assert np.all(np.abs(np.diff(tr.yaw[0])) < 0.1)  # smooth, no 2 pi jumps
    np.testing.assert_allclose(tr.cos_yaw[0], np.cos(true_yaw), atol=1e-12)
    np.testing.assert_allclose(tr.sin_yaw[0], np.sin(true_yaw), atol=1e-12)
    # The other way round (turning right through -pi).
    ob = vehicle(predictions=[Prediction(probability=1.0, dt=0.4, x=[0.0, -1.0], y=[0.0, 0.0], yaw=[-3.0, 3.0])])
    tr = build_tracks([ob], t, p_min=0.3, disks=3)
    assert abs(wrap(tr.yaw[0, 2] + np.pi)) < 1e-9
    assert np.all(np.abs(np.diff(tr.yaw[0])) < 0.2)


def test_constant_velocity_extrapolation_past_the_last_sample():
    dt_p = 0.3
    px = [0.0, 1.0, 2.5, 4.5]  # last samples at 0.6 s and 0.9 s: velocity (4.5 - 2.5) / 0.3
    py = [0.0, 0.2, 0.2, -0.4]
    pyaw = [0.0, 0.1, 0.0, -0.3]
    ob = vehicle(predictions=[Prediction(probability=1.0, dt=dt_p, x=px, y=py, yaw=pyaw)])
    t = grid(0.1, 31)  # to 3.0 s
    tr = build_tracks([ob], t, p_min=0.3, disks=3)
    t_last = 0.9
    beyond = t > t_last + 1e-9
    vx, vy = (4.5 - 2.5) / dt_p, (-0.4 - 0.2) / dt_p
    np.testing.assert_allclose(tr.x[0, beyond], 4.5 + vx * (t[beyond] - t_last), atol=1e-9)
    np.testing.assert_allclose(tr.y[0, beyond], -0.4 + vy * (t[beyond] - t_last), atol=1e-9)
    np.testing.assert_allclose(tr.yaw[0, beyond], -0.3, atol=1e-12)
    inside = ~beyond
    np.testing.assert_allclose(tr.x[0, inside], lerp_samples(t[inside], dt_p, px), atol=1e-12)
    # Continuous at the last sample.
    assert tr.x[0, 9] == pytest.approx(4.5) and tr.y[0, 9] == pytest.approx(-0.4)


def test_single_sample_prediction_extrapolates_with_obstacle_speed():
    ob = vehicle(
        x=9.0,
        y=9.0,
        yaw=0.0,
        v=4.0,
        predictions=[Prediction(probability=1.0, dt=0.1, x=[1.0], y=[2.0], yaw=[np.pi / 3])],
    )
    t = grid(0.1, 11)
    tr = build_tracks([ob], t, p_min=0.3, disks=3)
    # From the prediction's pose (not the obstacle's), along its heading, at the obstacle's speed.
    np.testing.assert_allclose(tr.x[0], 1.0 + 4.0 * np.cos(np.pi / 3) * t, atol=1e-12)
    np.testing.assert_allclose(tr.y[0], 2.0 + 4.0 * np.sin(np.pi / 3) * t, atol=1e-12)
    np.testing.assert_allclose(tr.yaw[0], np.pi / 3, atol=1e-15)


def test_constant_velocity_when_no_predictions():
    ob = vehicle(x=10.0, y=-4.0, yaw=2.0, v=7.5, length=5.0, width=2.1)
    t = grid(0.1, 51)
    tr = build_tracks([ob], t, p_min=0.3, disks=3)
    assert tr.count == 1
    np.testing.assert_allclose(tr.x[0], 10.0 + 7.5 * np.cos(2.0) * t, atol=1e-12)
    np.testing.assert_allclose(tr.y[0], -4.0 + 7.5 * np.sin(2.0) * t, atol=1e-12)
    np.testing.assert_allclose(tr.yaw[0], 2.0, atol=0)
    assert tr.probability[0] == 1.0 and tr.hard[0]
    assert tr.length[0] == 5.0 and tr.width[0] == 2.1


def test_static_obstacles_do_not_move():
    t = grid(0.1, 31)
    still = Obstacle(id="s", kind="static", x=3.0, y=4.0, yaw=0.5, v=6.0)  # a speed given by mistake
    still1 = Obstacle(
        id="s1", kind="static", x=3.0, y=4.0, yaw=0.5, v=6.0,
        predictions=[Prediction(probability=1.0, dt=0.1, x=[5.0], y=[6.0], yaw=[0.5])],
    )  # fmt: skip
    tr = build_tracks([still, still1], t, p_min=0.3, disks=3)
    np.testing.assert_allclose(tr.x, [[3.0] * 31, [5.0] * 31], atol=0)
    np.testing.assert_allclose(tr.y, [[4.0] * 31, [6.0] * 31], atol=0)
    np.testing.assert_allclose(tr.yaw, 0.5, atol=0)


# --------------------------------------------------------------------------- probabilities
def _preds(*probs, K=3):
    return [
        Prediction(probability=p, dt=0.1, x=[float(i)] * K, y=[0.0] * K, yaw=[0.0] * K) for i, p in enumerate(probs)
    ]


def test_probabilities_are_renormalised_and_split_hard_soft():
    t = grid(0.1, 5)
    obs = [vehicle(id="a", predictions=_preds(0.2, 0.6)), vehicle(id="b", predictions=_preds(0.1, 0.1, 0.3))]
    tr = build_tracks(obs, t, p_min=0.3, disks=3)
    assert tr.count == 5
    np.testing.assert_allclose(tr.probability, [0.25, 0.75, 0.2, 0.2, 0.6], rtol=1e-12)
    np.testing.assert_array_equal(tr.hard, [False, True, False, False, True])
    np.testing.assert_array_equal(tr.obstacle, [0, 0, 1, 1, 1])
    assert tr.ids == ["a", "b"]
    # Each hypothesis keeps its own trajectory.
    np.testing.assert_allclose(tr.x[:, 0], [0.0, 1.0, 0.0, 1.0, 2.0])
    # Per obstacle they sum to one.
    for i in range(2):
        assert tr.probability[tr.obstacle == i].sum() == pytest.approx(1.0, rel=1e-12)


def test_all_zero_probabilities_become_uniform():
    tr = build_tracks([vehicle(predictions=_preds(0.0, 0.0, 0.0, 0.0))], grid(0.1, 5), p_min=0.3, disks=3)
    np.testing.assert_allclose(tr.probability, 0.25, rtol=1e-15)
    assert not tr.hard.any()
    tr = build_tracks([vehicle(predictions=_preds(0.0, 0.0))], grid(0.1, 5), p_min=0.5, disks=3)
    np.testing.assert_allclose(tr.probability, 0.5, rtol=1e-15)
    assert tr.hard.all()  # p == p_min counts as hard


def test_hard_threshold_is_inclusive():
    # 0.3 / (0.3 + 0.7) rounds to 0.3 within an ulp; it must still count as hard at p_min = 0.3.
    tr = build_tracks([vehicle(predictions=_preds(0.3, 0.7))], grid(0.1, 3), p_min=0.3, disks=3)
    np.testing.assert_array_equal(tr.hard, [True, True])
    tr = build_tracks([vehicle(predictions=_preds(0.29, 0.71))], grid(0.1, 3), p_min=0.3, disks=3)
    np.testing.assert_array_equal(tr.hard, [False, True])
    # Five equal hypotheses of 0.15: 0.15 / (5 x 0.15) rounds to 0.19999999999999998, still p_min = 0.2.
    tr = build_tracks([vehicle(predictions=_preds(*[0.15] * 5))], grid(0.1, 3), p_min=0.2, disks=3)
    assert np.all(tr.probability < 0.2)  # the rounding this case is about
    assert tr.hard.all()


# --------------------------------------------------------------------------- per-track geometry
def test_disk_geometry_per_track():
    t = grid(0.1, 3)
    obs = [
        vehicle(id=0, length=4.5, width=1.8, predictions=_preds(0.5, 0.5)),
        Obstacle(id=1, kind="pedestrian", x=0.0, y=0.0, yaw=0.0, length=0.6, width=0.8),
        Obstacle(id=2, kind="cyclist", x=0.0, y=0.0, yaw=0.0, length=1.8, width=0.7),
    ]
    tr = build_tracks(obs, t, p_min=0.3, disks=5)
    assert tr.disk_offsets.shape == (4, 5)
    for m in (0, 1, 3):  # the vehicle's two hypotheses and the cyclist: 5 disks
        L, W = tr.length[m], tr.width[m]
        np.testing.assert_allclose(tr.disk_offsets[m], np.array([-2, -1, 0, 1, 2]) * L / 5, atol=1e-15)
        assert tr.disk_radius[m] == pytest.approx(np.sqrt(W**2 / 4 + (L / 10) ** 2))
        assert tr.bound_radius[m] == pytest.approx(2 * L / 5 + tr.disk_radius[m])
    # The pedestrian: one disk of radius hypot(l, w) / 2 = 0.5, NaN-padded.
    assert tr.disk_offsets[2, 0] == 0.0 and np.all(np.isnan(tr.disk_offsets[2, 1:]))
    assert tr.disk_radius[2] == pytest.approx(0.5)
    assert tr.bound_radius[2] == pytest.approx(0.5)
    np.testing.assert_array_equal(tr.kind, ["vehicle", "vehicle", "pedestrian", "cyclist"])
    np.testing.assert_array_equal(tr.obstacle, [0, 0, 1, 2])


def test_no_obstacles():
    tr = build_tracks([], grid(0.1, 7), p_min=0.3, disks=3)
    assert tr.count == 0
    assert tr.x.shape == tr.y.shape == tr.yaw.shape == tr.cos_yaw.shape == (0, 7)
    assert tr.probability.shape == tr.hard.shape == tr.disk_radius.shape == (0,)
    assert tr.ids == []
