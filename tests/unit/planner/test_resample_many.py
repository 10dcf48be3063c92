"""obstacles._resample_many: many hypotheses on one time base at once, bit for bit the per-hypothesis _resample.

build_tracks groups the hypotheses of a request by (dt, sample count) and resamples each group with one set
of index arrays; the tracks (and so every plan) must stay exactly those of np.interp per hypothesis.
"""

from __future__ import annotations

import numpy as np
import pytest

from schemas.planner import Obstacle, Prediction
from services.planner.core.obstacles import _resample, _resample_many, build_tracks


@pytest.mark.parametrize(
    ("dt_grid", "K", "dt", "n"),
    [
        (0.1, 51, 0.1, 51),  # the closed loop's case: the grids coincide
        (0.1, 51, 0.1, 30),  # prediction shorter than the plan: extrapolated
        (0.1, 51, 0.25, 12),  # coarser samples, interpolated
        (0.2, 31, 0.07, 200),  # finer samples than the plan
        (0.1, 51, 0.5, 1),  # one sample: held at the fallback speed
        (0.05, 101, 0.3, 2),
    ],
)
def test_same_bits_as_one_at_a_time(dt_grid, K, dt, n):
    rng = np.random.default_rng(n)
    t = dt_grid * np.arange(K)
    H = 7
    xs = rng.normal(0.0, 30.0, (H, n)).cumsum(axis=1)
    ys = rng.normal(0.0, 30.0, (H, n)).cumsum(axis=1)
    yaws = rng.uniform(-np.pi, np.pi, (H, n))  # jumps of more than pi: unwrap matters
    v = rng.uniform(0.0, 12.0, H)
    x, y, yaw = _resample_many(t, dt, xs.tolist(), ys.tolist(), yaws.tolist(), v)
    for h in range(H):
        rx, ry, ryaw = _resample(t, dt, xs[h], ys[h], yaws[h], v[h])
        assert np.array_equal(x[h], rx) and np.array_equal(y[h], ry) and np.array_equal(yaw[h], ryaw)


def test_build_tracks_keeps_request_order_across_groups():
    """Hypotheses of different time bases interleaved over obstacles: rows stay in obstacle order."""
    t = 0.1 * np.arange(51)
    obs = []
    for i, (dt, n) in enumerate([(0.1, 51), (0.2, 11), (0.1, 51), (0.5, 3)]):
        preds = [
            Prediction(
                probability=p, dt=dt, x=[i + k * dt * (j + 1) for k in range(n)], y=[float(j)] * n, yaw=[0.0] * n
            )
            for j, p in enumerate((0.7, 0.3))
        ]
        obs.append(Obstacle(id=f"o{i}", kind="vehicle", x=float(i), y=0.0, yaw=0.0, v=1.0, predictions=preds))
    obs.insert(2, Obstacle(id="cv", kind="vehicle", x=50.0, y=5.0, yaw=0.5, v=3.0))
    tr = build_tracks(obs, t, p_min=0.1, disks=3)
    assert tr.obstacle.tolist() == [0, 0, 1, 1, 2, 3, 3, 4, 4]
    row = 0
    for ob in obs:
        for p in ob.predictions or [None]:
            if p is None:
                assert np.allclose(tr.x[row], 50.0 + 3.0 * np.cos(0.5) * t)
            else:
                want = _resample(t, p.dt, p.x, p.y, p.yaw, ob.v)
                assert np.array_equal(tr.x[row], want[0]) and np.array_equal(tr.y[row], want[1])
            row += 1
