"""Global route planning on the lane graph: continuity, lane changes, loops, failures."""

from __future__ import annotations

import numpy as np
import pytest

from paas.maps import LaneKey, RoadMap, RoutingError, parse_xodr, plan_route
from paas.maps.geometry import wrap_angle


def _assert_continuous(route, step):
    gaps = np.hypot(np.diff(route.x), np.diff(route.y))
    assert gaps.max() <= 2 * step
    assert np.abs(wrap_angle(np.diff(route.heading))).max() < 0.35
    chord = np.arctan2(np.diff(route.y), np.diff(route.x))
    assert np.abs(wrap_angle(chord - route.heading[:-1])).max() < 0.35
    np.testing.assert_allclose(route.s[0], 0.0)
    np.testing.assert_allclose(np.diff(route.s), gaps, atol=1e-3)  # chords of a curve are shorter
    n = len(route.x)
    for arr in (route.y, route.heading, route.s, route.lane_id, route.road, route.width, route.speed_limit):
        assert len(arr) == n


def _far_apart(roadmap):
    """Start on the lane point nearest one corner of the map, goal nearest the opposite corner."""
    lanes = [l for l in roadmap.lanes_of_type({"driving"}) if not l.in_junction]
    xy = np.concatenate([np.column_stack((l.x, l.y)) for l in lanes])
    owner = np.repeat(np.arange(len(lanes)), [len(l.x) for l in lanes])
    local = np.concatenate([np.arange(len(l.x)) for l in lanes])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    i = int(np.argmin(np.hypot(*(xy - lo).T)))
    j = int(np.argmin(np.hypot(*(xy - hi).T)))
    a = lanes[owner[i]]
    start = (float(a.x[local[i]]), float(a.y[local[i]]), float(a.heading[local[i]]))
    return start, (float(xy[j, 0]), float(xy[j, 1]))


@pytest.mark.parametrize("name", ["Town01", "Town02", "Town10HD", "Town04"])
def test_route_between_far_apart_points_is_continuous(town, name):
    roadmap = town(name)
    start, goal = _far_apart(roadmap)
    route = plan_route(roadmap, start, goal)
    assert route.length > 200.0
    assert np.hypot(route.x[0] - start[0], route.y[0] - start[1]) < 0.5
    assert np.hypot(route.x[-1] - goal[0], route.y[-1] - goal[1]) < 0.5
    _assert_continuous(route, roadmap.step)
    assert route.lanes[0] == roadmap.nearest_lane(*start).key
    # Consecutive lanes are graph edges; per-point lane ids follow the lane sequence.
    assert all(roadmap.graph.has_edge(a, b) for a, b in zip(route.lanes, route.lanes[1:], strict=False))
    assert set(zip(route.road, route.lane_id, strict=True)) <= {(k.road, k.lane) for k in route.lanes}
    assert np.all(route.width > 2.0)
    assert not np.isnan(route.speed_limit).any()


def test_town01_route_speed_limit_is_25_mph(town):
    roadmap = town("Town01")
    route = plan_route(roadmap, *_far_apart(roadmap))
    np.testing.assert_allclose(route.speed_limit, 25 * 0.44704)


def test_route_needing_a_lane_change(town):
    roadmap = town("Town10HD")
    src, dst = LaneKey("1", 0, -1), LaneKey("1", 0, -2)
    assert roadmap.graph.edges[src, dst]["kind"] == "lane_change"
    a, b = roadmap.lanes[src], roadmap.lanes[dst]
    route = plan_route(roadmap, (a.x[4], a.y[4], a.heading[4]), (b.x[-4], b.y[-4]))
    assert route.lanes == (src, dst)
    (change,) = route.lane_changes
    assert (change.from_lane, change.to_lane) == (src, dst)
    manoeuvre = route.s[change.end_index] - route.s[change.start_index]
    assert 20.0 < manoeuvre <= 30.0 + roadmap.step
    assert route.lane_change[change.start_index + 1 : change.end_index].all()
    assert route.lane_change.sum() < len(route.x) / 2
    assert route.lane_id[0] == -1 and route.lane_id[-1] == -2
    _assert_continuous(route, roadmap.step)


def test_goal_behind_start_on_same_lane_goes_round(town):
    roadmap = town("Town01")
    lane = roadmap.lanes[("0", 0, -1)]
    route = plan_route(roadmap, (lane.x[40], lane.y[40], lane.heading[40]), (lane.x[10], lane.y[10]))
    assert route.lanes[0] == route.lanes[-1] == lane.key and len(route.lanes) > 3
    assert route.length > lane.length
    _assert_continuous(route, roadmap.step)


def test_goal_ahead_on_same_lane(xodr, road):
    roadmap = RoadMap(parse_xodr(xodr(road())))
    route = plan_route(roadmap, (10.0, -1.75, 0.0), (60.0, -1.0), step=1.0)
    assert route.lanes == (LaneKey("1", 0, -1),)
    assert route.length == pytest.approx(50.0)
    assert len(route.x) == 51


def test_unreachable_goal_raises(xodr, road):
    doc = xodr(road("1") + road("2", y=100.0))
    roadmap = RoadMap(parse_xodr(doc))
    with pytest.raises(RoutingError):
        plan_route(roadmap, (10.0, -1.75, 0.0), (50.0, 98.25))
