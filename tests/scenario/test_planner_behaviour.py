"""Planner behaviour in a planner-only closed loop (replan every 0.1 s, perfect tracking).

Each test drives a scene from services.planner.scenarios and asserts an outcome that a wrong
planner would miss: it starts from rest, stops before a red light, keeps the time gap to a slower
lead, passes a parked car when the next lane is free, and falls back to braking when boxed in.
"""

from __future__ import annotations

import numpy as np
import pytest

from services.planner.core.params import PlannerParams, style_params
from services.planner.core.planner import Planner
from services.planner.scenarios import rollout, straight_request, vehicle

PATH_X = np.arange(0.0, 151.0)
PATH_Y = np.zeros_like(PATH_X)


@pytest.fixture(scope="module")
def planner():
    return Planner(PlannerParams())


def test_starts_from_standstill(planner):
    hist = rollout(planner, straight_request(v=0.0, desired_speed=10.0), steps=50)
    first = hist[0][1]
    assert first.status == "ok" and first.mode == "velocity_keeping"
    assert first.trajectory.v[0] == pytest.approx(0.0, abs=1e-9)
    assert first.trajectory.v[-1] > 3.0, "a start-up trajectory must actually accelerate"
    assert all(rep.status == "ok" for _, rep in hist)
    final = hist[-1][0].ego
    assert final.v > 6.0 and final.x > 20.0
    assert abs(final.y) < 0.05, "no lateral wander when starting on the reference line"


def test_stops_before_red_light(planner):
    stop_x = 40.0
    hist = rollout(planner, straight_request(v=10.0, stops=[(stop_x, 0.0, "red_light")]), steps=90)
    fronts = [req.ego.x + 0.5 * req.ego.length for req, _ in hist]
    fronts += [max(np.asarray(rep.trajectory.x) + 0.5 * req.ego.length) for req, rep in hist]
    assert max(fronts) <= stop_x + 0.05, "the front bumper passed the red light's stop point"
    ego = hist[-1][0].ego
    assert ego.v < 0.2, "the ego must come to a stop at the light"
    assert stop_x - (ego.x + 0.5 * ego.length) < 4.0, "it should stop near the line, not far before it"
    assert {rep.mode for _, rep in hist[-20:]} == {"stopping"}


def test_yellow_light_it_cannot_stop_for_is_ignored(planner):
    # 10 m/s with 8 m to the line needs 6.25 m/s^2 > comfortable braking: proceed.
    req = straight_request(v=10.0, stops=[(5.0 + 2.25 + 8.0, 0.0, "yellow_light")])
    rep = planner.plan(req)
    assert rep.status == "ok" and rep.mode == "velocity_keeping"
    assert rep.stats.active_stop is None
    # ... but one far enough away is a stop.
    rep = planner.plan(straight_request(v=10.0, stops=[(5.0 + 2.25 + 30.0, 0.0, "yellow_light")]))
    assert rep.stats.active_stop == pytest.approx(30.0, abs=0.05)
    assert max(rep.trajectory.x) + 2.25 <= 5.0 + 2.25 + 30.0 + 0.05


def test_follows_slower_lead_at_time_gap(planner):
    lead = vehicle(PATH_X, PATH_Y, 35.0, 0.0, 6.0, "lead")
    hist = rollout(planner, straight_request(v=10.0, obstacles=[lead], left=1.75), steps=150)
    sp = style_params(0.5)
    margins = []
    for req, rep in hist:
        assert rep.status == "ok"
        ob = req.obstacles[0]
        gap = (ob.x - 0.5 * ob.length) - (req.ego.x + 0.5 * req.ego.length)
        margins.append(gap - (sp.D0 + sp.tau * req.ego.v))
    assert min(margins) >= -planner.params.gap_tolerance - 0.05
    assert hist[-1][1].mode == "following" and hist[-1][1].stats.lead_id == "lead"
    v_end = np.array([req.ego.v for req, _ in hist[-30:]])
    assert np.all(np.abs(v_end - 6.0) < 1.0), "settles near the lead's speed"
    assert max(abs(req.ego.y) for req, _ in hist) < 0.05, "no passing when the next lane is not drivable"


def test_passes_parked_car_when_adjacent_lane_is_free(planner):
    parked = vehicle(PATH_X, PATH_Y, 40.0, 0.0, 0.0, "parked")
    hist = rollout(planner, straight_request(v=8.0, obstacles=[parked], left=5.25), steps=80)
    xs = np.array([req.ego.x for req, _ in hist])
    ys = np.array([req.ego.y for req, _ in hist])
    assert xs[-1] > 60.0, "the ego got past the parked car"
    alongside = np.abs(xs - 40.0) < 4.5
    assert alongside.any() and ys[alongside].min() > 2.0, "it passed by a lateral offset"
    assert all(rep.status == "ok" for _, rep in hist)
    assert abs(ys[-1]) < 1.0, "and returns towards the reference line afterwards"


def test_does_not_pass_when_adjacent_lane_is_occupied(planner):
    parked = vehicle(PATH_X, PATH_Y, 40.0, 0.0, 0.0, "parked")
    stream = [vehicle(PATH_X, PATH_Y, 5.0 + 9.0 * i, 3.5, 6.0, f"stream{i}") for i in range(-6, 10)]
    hist = rollout(planner, straight_request(v=6.0, obstacles=[parked, *stream], left=5.25), steps=80)
    for req, rep in hist:
        assert rep.status in ("ok", "fallback")
        for b in req.obstacles[1:]:
            assert not (abs(req.ego.x - b.x) < 4.5 and abs(req.ego.y - b.y) < 1.8), "overlap with the stream"
    last = hist[-1][0].ego
    assert last.x + 2.25 < 40.0 - 2.25, "stays behind the parked car"
    assert last.v < 0.5 and abs(last.y) < 0.5, "and waits in its lane"


def test_boxed_in_returns_fallback_stop(planner):
    blockers = [vehicle(PATH_X, PATH_Y, 13.0, d, 0.0, f"block{d}") for d in (0.0, 3.5)]
    rep = planner.plan(straight_request(v=10.0, obstacles=blockers, left=5.25))
    assert rep.status == "fallback" and rep.mode == "emergency_stop"
    v = np.asarray(rep.trajectory.v)
    assert v[0] == pytest.approx(10.0) and v[-1] == 0.0 and np.all(np.diff(v) <= 1e-9)
    assert rep.stats.collision_free == 0
    assert rep.stats.rejected["collision:block0.0"] > 0


def test_fallback_is_emergency_when_comfortable_braking_collides(planner):
    wall = vehicle(PATH_X, PATH_Y, 5.0 + 4.5 + 10.0, 0.0, 0.0, "wall")
    rep = planner.plan(straight_request(v=12.0, obstacles=[wall], left=1.75))
    assert rep.status == "fallback"
    a = np.asarray(rep.trajectory.a)
    assert a.min() < -style_params(0.5).a_brake_comfort - 1e-6, "comfortable braking collides: emergency decel"


def test_stitching_continues_previous_plan(planner):
    req = straight_request(v=8.0)
    first = planner.plan(req)
    import msgspec

    tr = first.trajectory
    nxt = msgspec.structs.replace(
        req, stamp=0.1, ego=msgspec.structs.replace(req.ego, x=tr.x[1] + 0.05, v=tr.v[1]), previous_trajectory=tr
    )
    rep = planner.plan(nxt)
    assert rep.trajectory.stitched and rep.stats.stitched
    assert rep.trajectory.x[0] == pytest.approx(tr.x[1], abs=1e-6)
    far = msgspec.structs.replace(nxt, ego=msgspec.structs.replace(nxt.ego, x=tr.x[1] + 3.0))
    assert not planner.plan(far).trajectory.stitched, "too far from the previous plan: no stitching"


def test_styles_change_behaviour(planner):
    lead = vehicle(PATH_X, PATH_Y, 60.0, 0.0, 5.0, "lead")
    gaps = {}
    for style in (0.0, 1.0):
        req = straight_request(v=5.0, obstacles=[lead], left=1.75, style=style)
        hist = rollout(planner, req, steps=120)
        last = hist[-1][0]
        gaps[style] = last.obstacles[0].x - last.ego.x
    assert gaps[0.0] > gaps[1.0] + 1.5, "a cautious style keeps a longer gap than a sporty one"


def test_unlikely_hypothesis_costs_but_does_not_block(planner):
    from schemas.planner import Prediction

    # A parked car beside the lane with a 5 % "may pull out" hypothesis into the ego's path.
    ob = vehicle(PATH_X, PATH_Y, 30.0, -3.0, 0.0, "maybe")
    stay = Prediction(probability=0.95, dt=0.5, x=[ob.x] * 11, y=[ob.y] * 11, yaw=[0.0] * 11)
    pull = Prediction(
        probability=0.05,
        dt=0.5,
        x=[ob.x + 0.5 * i for i in range(11)],
        y=[min(-3.0 + 0.6 * i, 0.0) for i in range(11)],
        yaw=[0.3] * 11,
    )
    import msgspec

    ob = msgspec.structs.replace(ob, predictions=[stay, pull])
    rep = planner.plan(straight_request(v=8.0, obstacles=[ob], left=1.75))
    assert rep.status == "ok", "an unlikely hypothesis must not freeze the ego"
    assert rep.cost["collision_risk"] >= 0.0
    hard = msgspec.structs.replace(
        ob, predictions=[msgspec.structs.replace(stay, probability=0.5), msgspec.structs.replace(pull, probability=0.5)]
    )
    rep_hard = planner.plan(straight_request(v=8.0, obstacles=[hard], left=1.75))
    assert rep_hard.stats.rejected.get("collision", 0) > rep.stats.rejected.get("collision", 0)


def test_merges_into_target_lane(planner):
    from schemas.planner import TargetLane

    req = straight_request(v=8.0, left=5.25, target_lane=TargetLane(d=3.5, width=3.5))
    first = planner.plan(req)
    assert first.mode == "merging", "with a free target lane the merge wins"
    hist = rollout(planner, req, steps=60)
    assert abs(hist[-1][0].ego.y - 3.5) < 0.5, "the ego ends in the target lane"


def test_merges_into_gap_between_two_vehicles(planner):
    from schemas.planner import TargetLane

    pv = vehicle(PATH_X, PATH_Y, 30.0, 3.5, 8.0, "pv")
    fv = vehicle(PATH_X, PATH_Y, 0.0, 3.5, 8.0, "fv")
    req = straight_request(v=8.0, left=5.25, obstacles=[pv, fv], target_lane=TargetLane(d=3.5, width=3.5))
    hist = rollout(planner, req, steps=60)
    for r, _ in hist:
        for ob in r.obstacles:
            assert not (abs(r.ego.x - ob.x) < 4.5 and abs(r.ego.y - ob.y) < 1.8)
    e = hist[-1][0]
    assert abs(e.ego.y - 3.5) < 0.6
    assert e.obstacles[1].x < e.ego.x < e.obstacles[0].x, "it slotted in between fv and pv"


def test_short_stop_is_planned_not_a_fallback(planner):
    # 5 m/s with 7.5 m to the line: a 1.7 m/s^2 stop, only possible with short terminal times.
    rep = planner.plan(straight_request(v=5.0, stops=[(5.0 + 2.25 + 7.5, 0.0, "red_light")]))
    assert rep.status == "ok" and rep.mode == "stopping"
    assert max(rep.trajectory.x) + 2.25 <= 5.0 + 2.25 + 7.5 + 0.05


def test_follower_closing_in_does_not_force_a_fallback(planner):
    # Waiting at a red light with a car coming up behind in the same lane: the follower keeps its gap.
    follower = vehicle(PATH_X, PATH_Y, 0.0, 0.0, 8.0, "follower")
    req = straight_request(v=0.0, obstacles=[follower], stops=[(5.0 + 2.25 + 0.5, 0.0, "red_light")], left=1.75)
    rep = planner.plan(req)
    assert rep.status == "ok" and rep.stats.followers == ["follower"]
    assert "collision:follower" not in rep.stats.rejected
    # A car in the next lane coming up behind is not a follower: it still constrains a lane change.
    beside = vehicle(PATH_X, PATH_Y, 0.0, 3.5, 12.0, "overtaker")
    rep = planner.plan(straight_request(v=8.0, obstacles=[beside], left=5.25))
    assert rep.stats.followers == [] and rep.stats.rejected.get("collision:overtaker", 0) > 0


def test_approaches_a_far_stop_from_rest(planner):
    # At rest 23 m before the goal with 15 m/s desired: no velocity-keeping target that fast stays short of
    # the stop, no rest-to-rest stop fits the horizon; the slow approach speeds keep it moving.
    req = straight_request(v=0.0, desired_speed=15.0, stops=[(5.0 + 2.25 + 23.0, 0.0, "goal")])
    hist = rollout(planner, req, steps=120)
    stop = 5.0 + 2.25 + 23.0
    # Planned all the way; only in the last few centimetres, crawling, may it brake as a fallback.
    assert all(rep.status == "ok" for q, rep in hist if stop - (q.ego.x + 2.25) > 0.3 or q.ego.v > 0.5)
    front = hist[-1][0].ego.x + 2.25
    assert 5.0 + 2.25 + 23.0 - 2.5 < front <= 5.0 + 2.25 + 23.0 + 0.05, "it drove up to the stop and held there"


def _closest_side_gap(hist, vid: str) -> float:
    """Smallest side gap (m) between the ego and vehicle `vid` while they overlap along x (both boxes along +x)."""
    gaps = [np.inf]
    for req, _ in hist:
        (b,) = (o for o in req.obstacles if o.id == vid)
        if abs(req.ego.x - b.x) < 0.5 * (req.ego.length + b.length):
            gaps.append(abs(req.ego.y - b.y) - 0.5 * (req.ego.width + b.width))
    return min(gaps)


@pytest.mark.parametrize("ahead", [9.0, 12.0])
def test_keeps_a_side_gap_to_a_car_cutting_in(planner, ahead):
    """A car 0.7 m into the ego's lane at 13 m/s, the ego at 15 m/s, the lane to the right free (cut_in on
    Town04): without the moving-vehicle margin the ego squeezes past it half a lane over at a 0.2-0.65 m side
    gap, which is what the cutter hits; with it the gap is at least 0.65 m and 0.45 m wider."""
    cutter = vehicle(PATH_X, PATH_Y, 5.0 + ahead, 0.7, 13.0, "cutter")
    scene = straight_request(v=15.0, obstacles=[cutter], left=1.75, right=-5.25, desired_speed=15.0)
    plain = _closest_side_gap(rollout(Planner(PlannerParams(vehicle_margin=0.0)), scene, steps=60), "cutter")
    assert plain < 0.66
    hist = rollout(planner, scene, steps=60)
    assert all(rep.status == "ok" for _, rep in hist)
    gap = _closest_side_gap(hist, "cutter")
    assert gap >= 0.65 and gap >= plain + 0.45
