"""PipelineCore on Town01 (one lane each way, traffic lights): reference path, bounds, lights, goal, obstacles."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from paas.maps import LaneKey
from schemas.planner import Prediction
from services.planner.pipeline.core import (
    CoreConfig,
    OffRoute,
    PipelineCore,
    StaleInputs,
    braking_trajectory,
    fallback_command,
)
from tests.unit.planner_pipeline import scenes as sc

APPROACH, JUNCTION, EXIT = LaneKey("1", 0, 1), LaneKey("41", 0, 1), LaneKey("0", 0, 1)
OUR_LIGHT = "360"  # controls 41:0:1 (straight on, our route) and 27:0:1 (right turn)
OTHER_LIGHTS = ("362", "361")  # the same junction's other approaches


@pytest.fixture(scope="module")
def town01(town):
    return town("Town01")


@pytest.fixture(scope="module")
def route(town01):
    """~143 m: 90 m of straight approach, straight through the junction, 30 m beyond."""
    return sc.route_through(town01, [APPROACH, JUNCTION, EXIT], back=90.0, ahead=30.0)


@pytest.fixture
def core(town01, route):
    return PipelineCore(town01, route, CoreConfig())


def _route_s_of(route, x, y):
    rx, ry = np.asarray(route.x), np.asarray(route.y)
    cs = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(rx), np.diff(ry)))])
    return float(cs[int(np.argmin(np.hypot(rx - x, ry - y)))])


# ---------------------------------------------------------------------------- reference path


def test_reference_path_starts_near_the_ego_and_runs_ahead_along_the_route(core, route):
    ego = sc.ego_at(route, 20.0, v=8.0, lateral=0.3)
    req = core.step(sc.frame(ego))
    xy = sc.path_xy(req)
    gaps = np.hypot(*np.diff(xy, axis=0).T)
    assert len(xy) >= 2
    assert gaps.min() > 1e-3 and gaps.max() <= 2.0  # no duplicates, no jumps
    assert gaps.max() <= 1.0 + 1e-6  # downsampled from the route's 0.5 m to ~1 m
    # Starts a little behind the ego (so the ego projects inside), runs >= 60 m ahead on the route.
    s_first = _route_s_of(route, *xy[0])
    s_last = _route_s_of(route, *xy[-1])
    assert 20.0 - 11.0 <= s_first <= 20.0 - 9.0
    assert s_last >= 20.0 + 60.0
    assert sc.distance_to_polyline(np.asarray(route.x), np.asarray(route.y), xy).max() < 0.05
    # Long enough for the horizon at speed: v * 5 s * 1.5 + 30 m.
    fast = core.step(sc.frame(sc.ego_at(route, 20.0, v=12.0), tick=2))
    assert len(fast.reference_path.x) > len(req.reference_path.x)
    reply = sc.plan(req)
    assert reply.status == "ok", reply.error


def test_request_identity_ego_and_stamp(core, route):
    ego = sc.ego_at(route, 10.0, v=6.0)
    req = core.step(sc.frame(ego, tick=42, stamp=2.1))
    assert req.request_id == f"{sc.SESSION}-42"
    assert req.stamp == 2.1
    assert (req.ego.x, req.ego.y, req.ego.yaw, req.ego.v) == (ego.x, ego.y, ego.yaw, ego.v)
    assert (req.ego.length, req.ego.width) == (ego.length, ego.width)


def test_progress_along_the_route_is_monotone(core, route):
    first = core.step(sc.frame(sc.ego_at(route, 30.0), tick=1))
    back = core.step(sc.frame(sc.ego_at(route, 28.5), tick=2))  # jitter backwards
    assert core.explain["route_s"] == pytest.approx(30.0, abs=0.05)
    assert back.reference_path.x[0] == first.reference_path.x[0]
    later = core.step(sc.frame(sc.ego_at(route, 34.0), tick=3))
    assert core.explain["route_s"] == pytest.approx(34.0, abs=0.05)
    # Re-anchored on a fixed grid: the points still ahead are the same points.
    assert set(np.round(later.reference_path.x, 6)) & set(np.round(first.reference_path.x, 6))


def test_path_extends_straight_past_the_route_end_with_a_goal_stop(core, route):
    req = core.step(sc.frame(sc.ego_at(route, route.length - 20.0, v=5.0)))
    goals = [st for st in req.stops if st.kind == "goal"]
    assert len(goals) == 1
    # Half the ego length + 1 m past the route end, on the straight extension.
    past = math.hypot(goals[0].x - route.x[-1], goals[0].y - route.y[-1])
    assert abs(past - (0.5 * 4.5 + 1.0)) < 0.05
    xy = sc.path_xy(req)
    end_heading = math.atan2(route.y[-1] - route.y[-2], route.x[-1] - route.x[-2])
    beyond = xy[np.hypot(xy[:, 0] - route.x[-1], xy[:, 1] - route.y[-1]).argmin() :]
    assert len(beyond) > 30  # >= 60 m ahead although the route ends 20 m ahead
    headings = np.arctan2(np.diff(beyond[:, 1]), np.diff(beyond[:, 0]))
    assert np.allclose(headings, end_heading, atol=1e-6)
    assert sc.plan(req).status == "ok"


def test_no_goal_stop_while_the_route_end_is_beyond_the_path(core, route):
    req = core.step(sc.frame(sc.ego_at(route, 5.0, v=5.0)))
    assert not [st for st in req.stops if st.kind == "goal"]


# ---------------------------------------------------------------------------- road bounds


def test_single_lane_road_bounds_are_the_ego_lane(core, route, town01):
    req = core.step(sc.frame(sc.ego_at(route, 20.0)))
    left, right = np.asarray(req.road.left), np.asarray(req.road.right)
    assert len(left) == len(right) == len(req.reference_path.x)
    half = 0.5 * town01.lanes[APPROACH].width.mean()
    approach = slice(0, 50)  # on road 1: one lane per direction, the other is opposite
    np.testing.assert_allclose(left[approach], half, atol=0.05)
    np.testing.assert_allclose(right[approach], -half, atol=0.05)
    assert np.all(left > 0.5 * req.ego.width) and np.all(right < -0.5 * req.ego.width)


def _route_lateral(route, x, y):
    """(route s, signed lateral offset, left > 0) of a point, from the nearest route point."""
    rx, ry = np.asarray(route.x), np.asarray(route.y)
    i = int(np.argmin(np.hypot(rx - x, ry - y)))
    j = min(i + 1, len(rx) - 1)
    i = j - 1
    h = math.atan2(ry[j] - ry[i], rx[j] - rx[i])
    return _route_s_of(route, x, y), -math.sin(h) * (x - rx[i]) + math.cos(h) * (y - ry[i])


def test_static_obstacle_in_the_lane_opens_the_opposite_lane_to_pass(core, route, town01):
    ego = sc.ego_at(route, 5.0, v=8.0)
    box = sc.actor(route, 30.0, kind="static", oid="box", length=2.0, width=1.5)
    req = core.step(sc.frame(ego, actors=[box]))
    s, ref = np.array([_route_lateral(route, x, y) for x, y in sc.path_xy(req)]).T
    left = np.asarray(req.road.left) + ref  # the bounds in route-lateral terms (the reference swings round the box)
    right = np.asarray(req.road.right) + ref
    width = town01.lanes[APPROACH].width.mean()
    assert core.explain["passing"] == "box"
    np.testing.assert_allclose(left[s < 50.0], 1.5 * width, atol=0.05)  # own half lane + the opposite lane
    np.testing.assert_allclose(left[(s > 53.0) & (s < 85.0)], 0.5 * width, atol=0.05)  # back in lane 20 m past
    np.testing.assert_allclose(right, -0.5 * width, atol=0.05)
    # The reference runs pass_clearance_m + half the ego left of the box's side beside it, on the route elsewhere.
    beside = np.abs(s - 30.0) < 1.0
    np.testing.assert_allclose(ref[beside], 0.75 + 1.2 + 0.5 * ego.width, atol=0.05)
    ramp = 3.0 * 8.0  # pass_ramp_s x the ego's speed (more than pass_ramp_m)
    np.testing.assert_allclose(ref[(s < 30.0 - 1.0 - 1.6 - ramp) | (s > 30.0 + 1.0 + 1.6 + 18.4)], 0.0, atol=0.05)
    # quintic ramps (1 m spacing): slope at most 15/8 of shift / ramp, no sideways step
    assert np.abs(np.diff(ref)).max() <= 1.875 * ref.max() / 18.4 + 0.02
    reply = sc.plan(req)
    assert reply.status == "ok", reply.error
    # The plan goes round it on the left rather than through it.
    d = [
        -math.sin(box.yaw) * (x - box.x) + math.cos(box.yaw) * (y - box.y)
        for x, y in zip(reply.trajectory.x, reply.trajectory.y, strict=True)
    ]
    along = [
        math.cos(box.yaw) * (x - box.x) + math.sin(box.yaw) * (y - box.y)
        for x, y in zip(reply.trajectory.x, reply.trajectory.y, strict=True)
    ]
    beside = [di for di, a in zip(d, along, strict=True) if abs(a) < 2.0]
    assert not beside or min(beside) > 1.5


@pytest.mark.parametrize(
    ("kind", "s", "lateral", "v"),
    [
        ("vehicle", 30.0, 0.0, 0.0),  # a standing vehicle (a queue, a lead): never passed on the opposite lane
        ("static", 30.0, -4.0, 0.0),  # a prop beside the lane, not in it
        ("static", 60.0, 0.0, 0.0),  # in the lane but beyond 40 m
        ("static", 2.0, 0.0, 0.0),  # behind the ego's front bumper
    ],
)
def test_opposite_lane_stays_closed_otherwise(core, route, kind, s, lateral, v):
    ego = sc.ego_at(route, 5.0, v=8.0)
    req = core.step(sc.frame(ego, actors=[sc.actor(route, s, lateral, kind=kind, v=v)]))
    assert core.explain["passing"] is None
    assert max(req.road.left) < 2.5


# ---------------------------------------------------------------------------- traffic lights


def test_red_light_on_the_route_gives_a_stop_at_its_line(core, route, town01):
    req = core.step(sc.frame(sc.ego_at(route, 40.0), lights=[sc.light(town01, OUR_LIGHT, "red")]))
    (stop,) = req.stops
    assert stop.kind == "red_light"
    entry = town01.lanes[JUNCTION]
    assert math.hypot(stop.x - entry.x[0], stop.y - entry.y[0]) < 0.3
    reply = sc.plan(req)
    assert reply.status == "ok", reply.error
    assert reply.stats.active_stop == pytest.approx(_route_s_of(route, stop.x, stop.y) - 40.0 - 2.25, abs=0.6)
    # The front bumper never passes the line.
    front = [_route_s_of(route, x, y) + 2.25 for x, y in zip(reply.trajectory.x, reply.trajectory.y, strict=True)]
    assert max(front) <= _route_s_of(route, stop.x, stop.y) + 0.5


def test_yellow_light_is_passed_as_yellow(core, route, town01):
    req = core.step(sc.frame(sc.ego_at(route, 40.0), lights=[sc.light(town01, OUR_LIGHT, "yellow")]))
    assert [st.kind for st in req.stops] == ["yellow_light"]


@pytest.mark.parametrize("state", ["green", "off"])
def test_green_or_dark_light_gives_no_stop(core, route, town01, state):
    req = core.step(sc.frame(sc.ego_at(route, 40.0), lights=[sc.light(town01, OUR_LIGHT, state)]))
    assert req.stops == []


def test_red_light_of_another_approach_gives_no_stop(core, route, town01):
    lights = [sc.light(town01, other, "red") for other in OTHER_LIGHTS]
    req = core.step(sc.frame(sc.ego_at(route, 40.0), lights=[*lights, sc.light(town01, OUR_LIGHT, "green")]))
    assert req.stops == []


def test_light_states_override_ground_truth(core, route, town01):
    lights = [sc.light(town01, OUR_LIGHT, "green")]
    req = core.step(sc.frame(sc.ego_at(route, 40.0), lights=lights), light_states={OUR_LIGHT: "red"})
    assert [st.kind for st in req.stops] == ["red_light"]


def test_red_light_already_passed_gives_no_stop(core, route, town01):
    s_line = _route_s_of(route, town01.lanes[JUNCTION].x[0], town01.lanes[JUNCTION].y[0])
    req = core.step(sc.frame(sc.ego_at(route, s_line + 3.0), lights=[sc.light(town01, OUR_LIGHT, "red")]))
    assert [st.kind for st in req.stops] == ["goal"]


def test_light_without_stop_points_stops_at_the_controlled_lane_entry(core, route, town01):
    bare = sc.light(town01, OUR_LIGHT, "red")
    bare.stop_x, bare.stop_y = [], []
    (stop,) = core.step(sc.frame(sc.ego_at(route, 40.0), lights=[bare])).stops
    entry = town01.lanes[JUNCTION]
    assert math.hypot(stop.x - entry.x[0], stop.y - entry.y[0]) < 0.3


def test_light_naming_its_approach_lane_stops_at_the_approach_end(core, route, town01):
    approach_only = sc.light(town01, OUR_LIGHT, "red")
    approach_only.lanes, approach_only.stop_x, approach_only.stop_y = [APPROACH.name], [], []
    (stop,) = core.step(sc.frame(sc.ego_at(route, 40.0), lights=[approach_only])).stops
    end = town01.lanes[APPROACH]
    assert math.hypot(stop.x - end.x[-1], stop.y - end.y[-1]) < 0.3


# ---------------------------------------------------------------------------- speed, freshness


@pytest.mark.parametrize(("cap", "expected"), [(8.0, 8.0), (20.0, 25 * 0.44704)])
def test_desired_speed_is_the_lower_of_limit_and_cap(town01, route, cap, expected):
    core = PipelineCore(town01, route, CoreConfig(speed_cap=cap))
    assert core.step(sc.frame(sc.ego_at(route, 10.0))).desired_speed == pytest.approx(expected)


def test_stale_ground_truth_gives_a_safe_stop(core, route):
    gt = sc.frame(sc.ego_at(route, 10.0, v=9.0), tick=10, stamp=1.0)
    out = core.step(gt, now=1.0 + CoreConfig().max_input_age_s + 0.05)
    assert isinstance(out, StaleInputs)
    command = fallback_command(sc.SESSION, out.tick, out.stamp, out.ego, out.detail, decel=4.0)
    assert (command.status, command.tick, command.source) == ("fallback", 10, "pipeline")
    v = np.asarray(command.trajectory.v)
    assert v[0] == pytest.approx(9.0) and v[-1] == 0.0 and np.all(np.diff(v) <= 0.0)
    assert isinstance(core.step(gt, now=1.2), type(core.step(gt)))  # fresh enough: a request again


def test_out_of_order_ground_truth_is_stale(core, route):
    core.step(sc.frame(sc.ego_at(route, 10.0), tick=10, stamp=1.0))
    assert isinstance(core.step(sc.frame(sc.ego_at(route, 10.0), tick=9, stamp=0.95)), StaleInputs)


def test_ego_far_from_the_route_gives_a_safe_stop(core, route):
    assert isinstance(core.step(sc.frame(sc.ego_at(route, 10.0, lateral=30.0))), OffRoute)


def test_braking_trajectory_follows_the_current_curvature():
    from schemas.session import EgoTruth

    tr = braking_trajectory(EgoTruth(x=0.0, y=0.0, yaw=0.0, v=10.0, kappa=0.05), 3.0, decel=4.0)
    assert tr.stamp == 3.0 and tr.t[0] == 0.0 and len(tr.t) == 51
    travelled = 10.0**2 / (2 * 4.0)
    assert math.hypot(tr.x[-1], tr.y[-1]) == pytest.approx(2 / 0.05 * math.sin(0.05 * travelled / 2), rel=1e-6)
    assert tr.y[-1] > 0.0 and tr.yaw[-1] == pytest.approx(0.05 * travelled)


# ---------------------------------------------------------------------------- obstacles, predictions, stitching


def test_actors_become_obstacles_within_the_radius(core, route):
    ego = sc.ego_at(route, 10.0)
    actors = [
        sc.actor(route, 40.0, oid="lead", v=5.0),
        sc.actor(route, 30.0, 2.5, kind="pedestrian", oid="ped", v=1.2, length=0.5, width=0.5),
        sc.actor(route, 25.0, -3.0, kind="static", oid="cone", v=0.3, length=0.4, width=0.4),
        sc.actor(route, 20.0, 4.0, oid="reversing", v=-1.0),
        sc.actor(route, 10.0, 95.0, oid="far"),
    ]
    req = core.step(sc.frame(ego, actors=actors))
    by_id = {ob.id: ob for ob in req.obstacles}
    assert set(by_id) == {"lead", "ped", "cone", "reversing"}
    assert [ob.id for ob in req.obstacles] == ["reversing", "cone", "ped", "lead"]  # nearest first
    assert by_id["ped"].kind == "pedestrian" and by_id["cone"].kind == "static"
    assert by_id["cone"].v == 0.0
    assert by_id["reversing"].v == 1.0
    assert math.cos(by_id["reversing"].yaw - actors[3].yaw) == pytest.approx(-1.0)
    assert all(ob.predictions == [] for ob in req.obstacles)  # constant velocity without predictions
    assert sc.plan(req).status == "ok"


def test_actors_that_cannot_reach_the_candidates_within_the_horizon_are_left_out(town01, core, route):
    """Only actors that can come near the band the ego's candidates can occupy go into the request."""
    ego = sc.ego_at(route, 10.0, v=8.0)

    def towards_path(a):  # on the path's left, heading right: straight at it
        return msgspec.structs.replace(a, yaw=a.yaw - math.pi / 2)

    actors = [
        sc.actor(route, 40.0, 25.0, kind="pedestrian", oid="ped_standing", length=0.5, width=0.5),
        towards_path(sc.actor(route, 40.0, 25.0, kind="pedestrian", oid="ped_walking", v=1.5, length=0.5, width=0.5)),
        towards_path(sc.actor(route, 45.0, 30.0, oid="car_coming", v=8.0)),
        sc.actor(route, 45.0, 30.0, kind="pedestrian", oid="ped_predicted", length=0.5, width=0.5),
        sc.actor(route, 30.0, 6.0, kind="pedestrian", oid="ped_near", length=0.5, width=0.5),
    ]
    gt = sc.frame(ego, tick=20, stamp=1.0, actors=actors)
    # ped_predicted stands now, but its hypothesis runs onto the path within the horizon.
    p = actors[3]
    t = np.linspace(0.0, 1.0, 50)
    x0, y0 = sc.pose(route, 45.0)[:2]
    runs_in = Prediction(
        probability=0.8, dt=0.1, x=(p.x + t * (x0 - p.x)).tolist(), y=(p.y + t * (y0 - p.y)).tolist(), yaw=[0.0] * 50
    )
    req = core.step(gt, predictions={"ped_predicted": [runs_in]}, predictions_stamp=1.0)
    ids = {ob.id for ob in req.obstacles}
    # 25 m aside: standing, or walking 7.5 m in 5 s, it stays clear; the car covers 40 m; the hypothesis
    # reaches the path; 6 m aside is within the clearance of the band (road bounds + half the ego's diagonal).
    assert ids == {"car_coming", "ped_predicted", "ped_near"}, ids
    every = PipelineCore(town01, route, CoreConfig(obstacle_clearance_m=1000.0))
    assert {ob.id for ob in every.step(gt).obstacles} == {a.id for a in actors}  # a huge clearance keeps all


def _hypothesis(a, dt=0.1, n=50):
    t = dt * np.arange(n)
    return Prediction(
        probability=0.9,
        dt=dt,
        x=(a.x + a.v * t * math.cos(a.yaw)).tolist(),
        y=(a.y + a.v * t * math.sin(a.yaw)).tolist(),
        yaw=[a.yaw] * n,
    )


def test_fresh_predictions_are_used_and_retimed(core, route):
    lead = sc.actor(route, 40.0, oid="lead", v=5.0)
    gt = sc.frame(sc.ego_at(route, 10.0), tick=20, stamp=1.0, actors=[lead])
    hyp = _hypothesis(lead)
    req = core.step(gt, predictions={"lead": [hyp]}, predictions_stamp=0.8)
    (ob,) = req.obstacles
    (p,) = ob.predictions
    # Sample 0 is the request's stamp: 0.2 s into the hypothesis.
    assert p.x[0] == pytest.approx(hyp.x[2]) and p.y[0] == pytest.approx(hyp.y[2])
    assert len(p.x) == len(hyp.x) - 2
    assert core.explain["predicted"] == 1
    assert sc.plan(req).status == "ok"
    same = core.step(sc.frame(gt.ego, tick=21, stamp=1.05, actors=[lead]), predictions={"lead": [hyp]})
    assert same.obstacles[0].predictions[0].x == hyp.x  # no stamp given: valid from the frame's stamp


def test_stale_predictions_are_ignored(core, route):
    lead = sc.actor(route, 40.0, oid="lead", v=5.0)
    gt = sc.frame(sc.ego_at(route, 10.0), tick=20, stamp=1.0, actors=[lead])
    req = core.step(gt, predictions={"lead": [_hypothesis(lead)]}, predictions_stamp=0.5)
    assert req.obstacles[0].predictions == []
    assert core.explain["predicted"] is None


def test_previous_reply_is_sent_for_stitching(core, route):
    gt = sc.frame(sc.ego_at(route, 10.0, v=8.0), tick=1, stamp=0.05)
    first = core.step(gt)
    assert first.previous_trajectory is None
    reply = sc.plan(first)
    core.observe_reply(reply)
    tr = reply.trajectory
    ego = gt.ego.__class__(x=tr.x[1], y=tr.y[1], yaw=tr.yaw[1], v=tr.v[1], a=tr.a[1], kappa=tr.kappa[1])
    second = core.step(sc.frame(ego, tick=3, stamp=0.15))
    assert second.previous_trajectory is tr
    assert sc.plan(second).stats.stitched
    core.observe_reply(None)
    assert core.step(sc.frame(ego, tick=4, stamp=0.2)).previous_trajectory is None
    core.observe_reply(reply)
    assert core.step(sc.frame(ego, tick=200, stamp=10.0)).previous_trajectory is None  # too old to stitch


# ---------------------------------------------------------------------------- parked vehicles (perceived)

# A perceived parked car: its filtered speed jitters up to ~0.8 m/s and its box centre by a few decimetres
# while the track settles (measured on static_obstacle), heading flipping by pi (the box's ambiguity).
JITTER_V = [0.33, 0.67, 0.79, 0.08, 0.56, 0.31, 0.04, 0.19, 0.29, 0.6, 0.25, 0.16, 0.21, 0.07, 0.7, 0.11]
JITTER_D = [0.0, 0.4, 0.8, 0.9, 0.7, 0.9, 0.8, 1.0, 0.9, 0.8, 0.9, 0.9, 1.0, 0.8, 0.9, 0.9]


def _approach_parked_car(
    core, route, seconds: float, v_of=lambda k: JITTER_V[k % len(JITTER_V)], moving=0.0, start: int = 0
):
    """Frames at 10 Hz (from frame `start`) of the ego standing at s = 5 and a perceived car ahead at s ~ 35."""
    req = None
    for k in range(start, start + round(10 * seconds) + 1):
        car = sc.actor(route, 35.0 + moving * 0.1 * k, JITTER_D[k % len(JITTER_D)] - 0.5, oid="trk-7", v=v_of(k))
        car = msgspec.structs.replace(car, yaw=car.yaw + (math.pi if k % 3 == 0 else 0.0), length=4.5, width=1.8)
        req = core.step(sc.frame(sc.ego_at(route, 5.0, v=0.0), tick=2 * k + 1, actors=[car]))
    return req


def test_a_perceived_parked_car_is_passed_after_parked_after_s_despite_speed_jitter(core, route):
    _approach_parked_car(core, route, 3.5)
    assert core.explain["passing"] is None  # not yet: it may be waiting
    assert 3.4 <= core.standing_for("trk-7") <= 3.6  # one clock since the first frame, never restarted
    req = _approach_parked_car(core, route, 0.9, start=36)  # the same car, 4.5 s in all
    assert core.explain["passing"] == "trk-7"
    assert max(req.road.left) > 2.5


def test_a_car_standing_on_the_oncoming_lane_is_never_passed_even_when_its_box_reaches_in(core, route, town01):
    """Recorded over the bus on perception: a car waiting on the oncoming lane, its perceived heading flipping to
    across the road (a standing car's heading is unobservable), was 'passed' into its own lane; the ego then stood
    nose to nose with it until the route timed out. A blocker's centre must be in the ego's lane."""
    width = float(town01.lanes[APPROACH].width.mean())
    for k in range(60):  # 6 s standing, long past parked_after_s
        across = k % 4 == 0
        car = sc.actor(route, 35.0, 0.5 * width + 1.2, oid="trk-11", v=0.0)  # centre on the oncoming lane
        car = msgspec.structs.replace(car, yaw=car.yaw + (math.pi / 2 if across else math.pi), length=4.5, width=1.8)
        req = core.step(sc.frame(sc.ego_at(route, 5.0, v=0.0), tick=2 * k + 1, actors=[car]))
        assert core.explain["passing"] is None, k
    assert max(req.road.left) < width  # the opposite lane stays closed
    # the same car standing in the ego's lane is passed (the rule above is about where its centre is)
    for k in range(60, 110):
        car = sc.actor(route, 35.0, 0.4, oid="trk-12", v=0.0)
        car = msgspec.structs.replace(car, yaw=car.yaw + (math.pi / 2 if k % 4 == 0 else 0.0), length=4.5, width=1.8)
        core.step(sc.frame(sc.ego_at(route, 5.0, v=0.0), tick=2 * k + 1, actors=[car]))
    assert core.explain["passing"] == "trk-12"


def test_a_slowly_creeping_car_is_never_taken_for_parked(core, route):
    # 0.6 m/s: under the speed tolerance, but it leaves its standing circle every ~2 s
    _approach_parked_car(core, route, 8.0, v_of=lambda k: 0.6, moving=0.6)
    assert core.explain["passing"] is None
    assert core.standing_for("trk-7") < 2.5


def test_the_head_of_a_queue_is_not_taken_for_parked_when_the_light_turns_green(core, route, town01):
    # the car ahead waits at our red light (its front ~4 m before the line) for 6 s; then the light turns
    # green and it has not moved off yet: it was queued, so its parked clock starts only now
    lead = msgspec.structs.replace(sc.actor(route, 83.0, oid="lead"), length=4.5, width=1.8)
    red = [sc.light(town01, OUR_LIGHT, "red")]
    for k in range(61):
        core.step(sc.frame(sc.ego_at(route, 60.0, v=0.0), tick=2 * k + 1, actors=[lead], lights=red))
    assert core.explain["passing"] is None
    for k in range(61, 61 + 30):  # 3 s of green with the lead still standing
        core.step(sc.frame(sc.ego_at(route, 60.0, v=0.0), tick=2 * k + 1, actors=[lead]))
    assert core.explain["passing"] is None
    for k in range(91, 91 + 15):  # 4.5 s since the light turned green: now it is a broken-down car
        core.step(sc.frame(sc.ego_at(route, 60.0, v=0.0), tick=2 * k + 1, actors=[lead]))
    assert core.explain["passing"] == "lead"
