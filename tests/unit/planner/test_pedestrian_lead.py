"""A pedestrian walking ahead in the ego's lane is its lead: only its t = 0 sample is projected up front
(planner._project_tracks), the rest of its track when the following mode needs it (`_along`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.planner import Obstacle, Prediction
from services.planner.core.planner import Planner
from services.planner.scenarios import straight_request


def walker(x: float, v: float, *, y: float = 0.0, oid: str = "ped", predicted: bool = False) -> Obstacle:
    preds = []
    if predicted:
        t = 0.1 * np.arange(51)
        preds = [Prediction(probability=1.0, dt=0.1, x=(x + v * t).tolist(), y=[y] * 51, yaw=[0.0] * 51)]
    return Obstacle(id=oid, kind="pedestrian", x=x, y=y, yaw=0.0, v=v, length=0.5, width=0.5, predictions=preds)


@pytest.mark.parametrize("predicted", [False, True])
def test_a_pedestrian_walking_ahead_in_the_lane_is_followed(predicted):
    planner = Planner()
    # Side walkers off the lane: projected at t = 0 only; the lead is projected over the whole horizon.
    others = [walker(30.0 + 5 * i, 1.0, y=4.5 + i, oid=f"side{i}", predicted=predicted) for i in range(3)]
    # One lane (no room to pass): the ego follows the walker.
    lead = walker(25.0, 1.2, predicted=predicted)
    req = straight_request(v=5.0, obstacles=[lead, *others], desired_speed=8.0, left=1.75)
    reply = planner.plan(req)
    assert reply.status == "ok", reply.error
    assert reply.stats.lead_id == "ped"
    assert reply.mode == "following" and reply.stats.per_mode["following"] > 0
    tr = reply.trajectory
    # Behind the walker at every step, by at least the standstill gap less half the boxes.
    ped_x = 25.0 + 1.2 * np.asarray(tr.t)
    gap = ped_x - np.asarray(tr.x) - 0.5 * (0.5 + req.ego.length)
    assert np.all(gap > 0.5), gap.min()
    assert all(math.isfinite(v) for v in tr.v)
