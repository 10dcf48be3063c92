"""The dataset sketch: labelled frames from the simulator, deterministic, labels consistent with the points."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.perception import Extrinsics
from services.perception.dataset import frames, write_run
from services.perception.detector import to_body


@pytest.mark.timeout(60)
def test_frames_are_deterministic_and_boxes_hold_their_returns(town, tmp_path):
    town("Town01")
    a = list(frames("junction_pedestrians", 1, 1.0, every=5))
    b = list(frames("junction_pedestrians", 1, 1.0, every=5))
    assert len(a) == 2 and all(
        np.array_equal(x[1], y[1]) and np.array_equal(x[2], y[2]) for x, y in zip(a, b, strict=True)
    )
    _, pts, boxes, classes, returns = a[-1]
    assert pts.dtype == np.float32 and pts.shape[1] == 4 and boxes.shape[1] == 7
    assert set(classes.tolist()) <= {0, 1, 2} and (returns > 0).any()
    body = to_body(pts, Extrinsics(z=1.9))
    # Every object with returns has about that many points inside its labelled box.
    for box, n in zip(boxes, returns, strict=True):
        if n == 0:
            continue
        x, y, _, L, W, H, yaw = (float(v) for v in box)
        c, s = math.cos(yaw), math.sin(yaw)
        u = c * (body[:, 0] - x) + s * (body[:, 1] - y)
        v = -s * (body[:, 0] - x) + c * (body[:, 1] - y)
        inside = (
            (np.abs(u) <= L / 2 + 0.1) & (np.abs(v) <= W / 2 + 0.1) & (body[:, 2] >= -0.1) & (body[:, 2] <= H + 0.1)
        )
        assert inside.sum() >= n - 1  # range noise may push a grazing return just outside
    n = write_run(tmp_path / "run.npz", "junction_pedestrians", 1, 1.0, every=5)
    data = np.load(tmp_path / "run.npz")
    assert n == 2 and data["offsets"][-1] == len(data["points"]) and data["box_offsets"][-1] == len(data["boxes"])
