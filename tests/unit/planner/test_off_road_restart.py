"""A slow ego at the lane's edge with its heading off the path may sweep its corner a little further out.

The request was recorded in `paas eval --in-process unprotected_left_turn --seeds 2 --ground-truth-objects`:
the ego stood 0.88 m right of a 4 m lane's centre, turned 12 deg to the right of the path, its front corner
already 0.25 m past the edge. Every move forward first swings that corner further out, so with the rule that
an edge overlap may never grow beyond its t = 0 value all candidates were off_road, and the ego stood until
the route timed out.
"""

from __future__ import annotations

import pathlib

import msgspec
import numpy as np

from schemas.planner import PlanRequest
from services.planner.core.params import PlannerParams
from services.planner.core.planner import Planner

RECORDED = pathlib.Path(__file__).with_name("data") / "stuck_at_lane_edge_turned.json"


def _request() -> PlanRequest:
    return msgspec.json.decode(RECORDED.read_bytes(), type=PlanRequest)


def _right_overlap(req: PlanRequest, traj) -> np.ndarray:
    """How far (m) the box's right side reaches past the right bound at each step (< 0: inside)."""
    px, py = np.asarray(req.reference_path.x), np.asarray(req.reference_path.y)
    right = np.asarray(req.road.right)
    out = []
    for x, y, yaw in zip(traj.x, traj.y, traj.yaw, strict=True):
        i = int(np.argmin(np.hypot(px - x, py - y)))
        h = np.arctan2(py[i + 1] - py[i], px[i + 1] - px[i])
        d = -np.sin(h) * (x - px[i]) + np.cos(h) * (y - py[i])
        rel = yaw - h
        ext = abs(0.5 * req.ego.length * np.sin(rel)) + abs(0.5 * req.ego.width * np.cos(rel))
        out.append(right[i] - (d - ext))
    return np.asarray(out)


def test_without_the_slack_no_candidate_moves_off():
    req = _request()
    reply = Planner(PlannerParams(off_road_restart_slack=0.0)).plan(req)
    assert reply.status == "fallback"
    assert reply.stats.rejected["off_road"] == reply.stats.candidates


def test_with_the_slack_it_drives_off_within_it():
    req = _request()
    p = PlannerParams()
    reply = Planner(p).plan(req)
    assert reply.status == "ok" and reply.trajectory.v[-1] > 1.0
    over = _right_overlap(req, reply.trajectory)
    assert over[0] > 0.1, "the corner starts past the edge"
    assert over.max() <= max(over[0], 0.0) + p.off_road_restart_slack + 0.05
    assert over[-1] < over[0], "and ends further in"


def test_the_slack_is_for_slow_starts_only():
    req = _request()
    moving = msgspec.structs.replace(req, ego=msgspec.structs.replace(req.ego, v=5.0), previous_trajectory=None)
    with_slack = Planner().plan(moving)
    without = Planner(PlannerParams(off_road_restart_slack=0.0)).plan(moving)
    assert with_slack.stats.rejected.get("off_road") == without.stats.rejected.get("off_road")
