"""PipelineCore on Town10HD's two-lane road 1: same-direction bounds and the lane change (merge, switch)."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from paas.maps import LaneKey, plan_route
from schemas.session import EgoTruth
from services.planner.pipeline.core import CoreConfig, PipelineCore, to_session_route
from tests.unit.planner_pipeline import scenes as sc

INNER, OUTER = LaneKey("1", 0, -1), LaneKey("1", 0, -2)  # same direction; lanes 1, 2 run the other way


@pytest.fixture(scope="module")
def town10(town):
    return town("Town10HD")


def _route(road_map, first, last):
    a, b = road_map.lanes[first], road_map.lanes[last]
    planned = plan_route(road_map, (a.x[4], a.y[4], a.heading[4]), (b.x[-4], b.y[-4]))
    assert planned.lanes == ((first,) if first == last else (first, last))
    return to_session_route(planned, sc.SESSION, "Town10HD")


@pytest.fixture(scope="module")
def change_route(town10):
    return _route(town10, INNER, OUTER)


def _on_lane(road_map, key, distance, v=8.0) -> EgoTruth:
    lane = road_map.lanes[key]
    i = int(np.searchsorted(lane.distance, distance))
    return EgoTruth(x=float(lane.x[i]), y=float(lane.y[i]), yaw=float(lane.heading[i]), v=v)


def _within_lane(road_map, key, req):
    """Reference points alongside the lane (not the straight extension past its end)."""
    xy = sc.path_xy(req)
    lane = road_map.lanes[key]
    return sc.distance_to_polyline(lane.x, lane.y, xy)


def _assert_continuous(req):
    gaps = np.hypot(*np.diff(sc.path_xy(req), axis=0).T)
    assert gaps.min() > 1e-3 and gaps.max() <= 1.1


@pytest.mark.parametrize(("key", "left_lanes", "right_lanes"), [(INNER, 0, 1), (OUTER, 1, 0)])
def test_bounds_add_same_direction_lanes_only(town10, key, left_lanes, right_lanes):
    route = _route(town10, key, key)
    req = PipelineCore(town10, route).step(sc.frame(sc.ego_at(route, 20.0)))
    left, right = np.asarray(req.road.left), np.asarray(req.road.right)
    w = 3.5
    np.testing.assert_allclose(left[:40], w / 2 + left_lanes * w, atol=0.05)  # never the opposite lanes 1, 2
    np.testing.assert_allclose(right[:40], -w / 2 - right_lanes * w, atol=0.05)  # never the shoulder
    assert sc.plan(req).status == "ok"


def test_lane_change_keeps_the_reference_on_the_current_lane_and_offers_the_target(town10, change_route):
    core = PipelineCore(town10, change_route, CoreConfig(lane_change_deadline_m=None))
    assert len(core.model.changes) == 1
    tick = 0
    for distance in (5.0, 30.0, 55.0, 75.0):  # before, into and past the route's manoeuvre, still in lane -1
        tick += 1
        req = core.step(sc.frame(_on_lane(town10, INNER, distance), tick=tick))
        _assert_continuous(req)
        along = _within_lane(town10, INNER, req)
        assert np.median(along) < 0.1 and along[:30].max() < 0.2  # on lane -1, not on the blended route
        assert req.target_lane is not None
        assert req.target_lane.d == pytest.approx(-3.5, abs=0.1)  # lane -2 is to the right
        assert req.target_lane.width == pytest.approx(3.5, abs=0.05)
        assert core.lane_changes_done == 0
        reply = sc.plan(req)
        assert reply.status == "ok", reply.error
        assert reply.stats.per_mode.get("merging", 0) > 0
    # In the new lane: the reference switches to it and no target lane is offered any more.
    req = core.step(sc.frame(_on_lane(town10, OUTER, 80.0), tick=tick + 1))
    assert core.lane_changes_done == 1 and req.target_lane is None
    along = _within_lane(town10, OUTER, req)
    assert np.median(along) < 0.1 and along[:20].max() < 0.2
    _assert_continuous(req)
    assert sc.plan(req).status == "ok"


def test_lane_change_deadline_switches_the_reference_at_the_manoeuvre(town10, change_route):
    core = PipelineCore(town10, change_route, CoreConfig(lane_change_deadline_m=0.0))
    (change,) = core.model.changes
    s0 = core.model.s[change.i0]
    core.step(sc.frame(_on_lane(town10, INNER, s0 - 10.0, v=5.0), tick=1))
    assert core.lane_changes_done == 0
    req = core.step(sc.frame(_on_lane(town10, INNER, s0 + 4.0, v=5.0), tick=2))  # (slow: the road curves here)
    assert core.lane_changes_done == 1 and req.target_lane is None
    assert np.median(_within_lane(town10, OUTER, req)) < 0.1
    reply = sc.plan(req)
    assert reply.status == "ok", reply.error


def test_closed_loop_lane_change_ends_in_the_target_lane(town10, change_route):
    """Planner-in-the-loop: the ego follows each plan for 0.1 s; the route's lane change gets done."""
    core = PipelineCore(town10, change_route)
    ego = sc.ego_at(change_route, 2.0, v=8.0)
    previous_start = None
    for k in range(115):
        req = core.step(sc.frame(ego, tick=k + 1, stamp=0.1 * (k + 1)))
        _assert_continuous(req)
        start = sc.path_xy(req)[0]
        if previous_start is not None:
            assert np.hypot(*(start - previous_start)) < 4.0  # re-anchored smoothly, even across the switch
        previous_start = start
        reply = sc.plan(req)
        assert reply.status != "error", reply.error
        core.observe_reply(reply)
        tr = reply.trajectory
        ego = EgoTruth(x=tr.x[1], y=tr.y[1], yaw=tr.yaw[1], v=tr.v[1], a=tr.a[1], kappa=tr.kappa[1])
    lane = town10.lanes[OUTER]
    assert sc.distance_to_polyline(lane.x, lane.y, np.array([[ego.x, ego.y]]))[0] < 0.5
    assert core.lane_changes_done == 1


def test_route_without_lane_names_just_follows_the_route(town10, change_route):
    bare = msgspec.structs.replace(change_route, lanes=[])
    core = PipelineCore(town10, bare)
    assert core.model.changes == []
    req = core.step(sc.frame(sc.ego_at(bare, 40.0)))
    assert req.target_lane is None
    _assert_continuous(req)
    xy = sc.path_xy(req)[:80]  # up to the route's end
    assert sc.distance_to_polyline(np.asarray(bare.x), np.asarray(bare.y), xy).max() < 0.05
    np.testing.assert_allclose(req.road.left, 1.75, atol=0.05)  # no map lanes: the route's own width
    assert sc.plan(req).status == "ok"


def test_two_lane_road_never_opens_the_oncoming_lane(town10):
    route = _route(town10, INNER, INNER)
    box = sc.actor(route, 30.0, kind="static", oid="box", length=2.0, width=1.5)
    core = PipelineCore(town10, route)
    req = core.step(sc.frame(sc.ego_at(route, 5.0, v=6.0), actors=[box]))
    assert core.explain["passing"] is None
    np.testing.assert_allclose(req.road.left, 1.75, atol=0.05)  # lane -2 to the right is the way round
    assert min(req.road.right) < -5.0


@pytest.mark.parametrize(("key", "outer"), [(INNER, [-3.5, 3.0]), (OUTER, [-3.0, 3.5])])
def test_outer_lateral_offsets_sit_on_the_lane_beside(town10, key, outer):
    """The planner's terminal offsets: the default grid, its outermost values moved onto the centre of the
    same-direction lane beside (3.5 m on Town10HD road 1), so a pass or a lane change ends centred there."""
    route = _route(town10, key, key)
    req = PipelineCore(town10, route).step(sc.frame(sc.ego_at(route, 20.0)))
    d = req.options.lateral_offsets
    assert [d[0], d[-1]] == pytest.approx(outer, abs=0.05)
    assert d[1:-1] == [-2.0, -1.0, 0.0, 1.0, 2.0]


def test_lateral_offsets_during_a_lane_change_are_relative_to_the_reference(town10, change_route):
    """While the reference still follows the lane being left, the lane beside is the target: 3.5 m over."""
    core = PipelineCore(town10, change_route)
    req = core.step(sc.frame(_on_lane(town10, INNER, 10.0)))
    assert core.explain["target_lane"] is not None
    assert min(req.options.lateral_offsets) == pytest.approx(-3.5, abs=0.05)


def _ending_lane_route(road_map):
    """Town10HD from junction lane 675:-1 towards road 10 (long_route_mixed's way): the lane beside on the right
    (675:-2) runs on for about 42 m, then the route goes on without one."""
    lane = road_map.lanes[LaneKey("675", 0, -1)]
    planned = plan_route(road_map, (lane.x[0], lane.y[0], lane.heading[0]), (97.54, 34.61))
    return to_session_route(planned, sc.SESSION, "Town10HD")


def test_lane_beside_is_not_offered_into_its_end(town10):
    """Within `side_lane_min_run_m` (30 m) of where the lane beside ends, the right bound is the ego lane's own
    edge: the ego never passes into a lane it could not leave again (long_route_mixed seeds 1 and 3 stood a
    lane's width off the route at a red light after passing the queue into a lane that ended). With the rule
    off (0 m) the lane is offered up to its end: 30 more path points (1 m apart) reach into it."""
    route = _ending_lane_route(town10)
    ego = sc.frame(sc.ego_at(route, 5.0, v=8.0))
    wide, lefts = {}, []
    for min_run in (30.0, 0.0):
        req = PipelineCore(town10, route, CoreConfig(side_lane_min_run_m=min_run)).step(ego)
        right = np.asarray(req.road.right)
        wide[min_run] = int(np.count_nonzero(right < -5.0))
        np.testing.assert_allclose(right[right > -5.0], -1.75, atol=0.05)  # else the own lane's edge
        lefts.append(req.road.left)
        assert sc.plan(req).status == "ok"
    assert np.all(np.asarray(lefts[0]) <= np.asarray(lefts[1]) + 1e-9)  # the rule only ever narrows
    assert wide[30.0] > 3 and wide[0.0] - wide[30.0] == pytest.approx(30, abs=2)


def test_lane_beside_into_its_end_stays_open_to_an_ego_in_it(town10):
    """An ego already in the ending lane keeps it up to its end (it must be able to drive out of it)."""
    route = _ending_lane_route(town10)
    core = PipelineCore(town10, route)
    req = core.step(sc.frame(sc.ego_at(route, 25.0, v=5.0, lateral=-3.5)))
    assert np.count_nonzero(np.asarray(req.road.right) < -5.0) > 15
