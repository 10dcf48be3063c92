"""Obstacles already inside the ego's clearance envelope at t = 0 (start_overlap.py), and the cyclist margin.

The geometry is checked against references written here (a brute-force segment distance, the disk
pairs of eq. 13); the rule on hand-made depth rows; the planner on scenes where the old behaviour
(every candidate rejected, a fallback stop) is the failure, and on scenes without such an obstacle,
where the rule must change nothing.
"""

from __future__ import annotations

import pathlib

import msgspec
import numpy as np
import pytest

from schemas.planner import Obstacle, PlanOptions, PlanRequest
from services.planner.core import start_overlap
from services.planner.core.collision import check, disk_model
from services.planner.core.obstacles import build_tracks, side_margins
from services.planner.core.params import PlannerParams
from services.planner.core.planner import Planner
from services.planner.scenarios import straight_request, vehicle

PX = np.arange(0.0, 151.0)
PY = np.zeros_like(PX)
EGO_OFF, EGO_R = disk_model(4.5, 1.8, 3)
EGO_R = float(EGO_R)
MARGIN = 0.2
T = 0.1 * np.arange(51)
RECORDED = pathlib.Path(__file__).with_name("data") / "stuck_beside_merged_box.json"


def brute_segment_distance(a0, a1, b0, b1, n=2001):
    """Distance between two segments by dense sampling of one and exact projection onto the other."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    pts = a0 + s * (a1 - a0)
    d = b1 - b0
    L2 = float(d @ d)
    t = np.clip(((pts - b0) @ d) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(n)
    return float(np.min(np.linalg.norm(pts - (b0 + t[:, None] * d), axis=1)))


def tracks_of(obstacles):
    return build_tracks(obstacles, T, p_min=0.1, disks=3)


# --------------------------------------------------------------------------- geometry
def test_segment_distance_matches_a_brute_force_reference():
    rng = np.random.default_rng(3)
    for _ in range(300):
        a, b = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        ya, yb = rng.uniform(-np.pi, np.pi, 2)
        ha, hb = rng.uniform(0.0, 2.5), rng.choice([0.0, rng.uniform(0.0, 2.5)])
        ua, ub = np.array([np.cos(ya), np.sin(ya)]), np.array([np.cos(yb), np.sin(yb)])
        got = start_overlap.segment_distance(a[0], a[1], ua[0], ua[1], ha, b[0], b[1], ub[0], ub[1], hb)
        want = brute_segment_distance(a - ha * ua, a + ha * ua, b - hb * ub, b + hb * ub)
        assert got == pytest.approx(want, abs=5e-3), (a, b, ya, yb, ha, hb)
    # crossing segments: distance 0; parallel side by side: the lateral gap
    assert start_overlap.segment_distance(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0) == 0.0
    assert start_overlap.segment_distance(0.0, 0.0, 1.0, 0.0, 1.5, 1.0, 2.5, -1.0, 0.0, 2.2) == pytest.approx(2.5)


def test_start_depth_is_the_capsule_depth_and_bounds_the_disk_depth():
    """q_0 = R_e + R_o + margin - segment distance, and q_0 >= the eq. 13 depth of the disks it envelops."""
    places = [(2.0, -2.6), (0.0, -2.0), (6.0, 0.0)]
    obs = [vehicle(PX, PY, 5.0 + s, d, 0.0, f"o{i}") for i, (s, d) in enumerate(places)]
    tr = tracks_of(obs)
    q0 = start_overlap.start_depth(5.0, 0.0, 0.0, EGO_OFF, EGO_R, tr, MARGIN)
    # o0: axes overlap along x, so the distance is the lateral 2.6 m; o1: 2.0 m; o2: ahead, gap 6 - 1.5 - 1.5 = 3 m
    want = EGO_R + tr.disk_radius + MARGIN - np.array([2.6, 2.0, 3.0])
    np.testing.assert_allclose(q0, want, atol=1e-9)
    for m in range(3):
        ego_c = 5.0 + EGO_OFF
        obs_c = tr.x[m, 0] + tr.disk_offsets[m]
        dist = np.hypot(ego_c[:, None] - obs_c[None, :], tr.y[m, 0])
        assert q0[m] >= np.max(EGO_R + tr.disk_radius[m] + MARGIN - dist) - 1e-12


# --------------------------------------------------------------------------- the rule
@pytest.mark.parametrize(
    ("capsule", "disk", "violates"),
    [
        ([0.3, 0.3, 0.3, 0.3], [0.2, 0.25, 0.2, 0.25], False),  # alongside at the same distance: scallops only
        ([0.3, 0.2, 0.1, -0.1, -0.3], [0.2, 0.1, 0.0, -0.2, -0.4], False),  # moving away
        ([0.3, 0.35, 0.4], [0.2, 0.25, 0.3], True),  # driving into it
        ([0.3, 0.3005, 0.3], [0.2, 0.2005, 0.2], False),  # round-off within tol
        ([0.3, 0.1, -0.1, 0.1], [0.2, 0.0, -0.2, 0.05], True),  # clears it, then touches it again: new contact
        ([0.3, 0.1, -0.1, 0.1], [0.2, 0.0, -0.2, -0.05], False),  # back in the envelope but no disk overlap
        ([-0.1, 0.05, 0.02], [-0.2, 0.01, -0.1], True),  # not in the envelope at t = 0: the plain check
    ],
)
def test_violations_follow_the_rule(capsule, disk, violates):
    got = start_overlap.violations(np.array([disk]), np.array([capsule]), 1e-3)
    assert bool(got[0]) is violates


def _line(x0, y0, vx, vy, yaw=None):
    """(1, K) constant-velocity ego trajectory with its heading cos, sin."""
    x, y = x0 + vx * T, y0 + vy * T
    h = np.arctan2(vy, vx) if yaw is None else yaw
    return x[None], y[None], np.full((1, T.size), np.cos(h)), np.full((1, T.size), np.sin(h))


def _tolerate(obstacles, traj):
    tr = tracks_of(obstacles)
    x, y, c, s = traj
    hits = check(x, y, None, EGO_OFF, EGO_R, tr, MARGIN, c, s)
    start = (float(x[0, 0]), float(y[0, 0]), float(np.arctan2(s[0, 0], c[0, 0])))
    new, examined, q0_e, tol_e = start_overlap.tolerate(hits, x, y, c, s, EGO_OFF, EGO_R, tr, MARGIN, start, 1e-3)
    q0 = start_overlap.start_depth(*start, EGO_OFF, EGO_R, tr, MARGIN)
    np.testing.assert_allclose(q0_e, q0[examined])
    assert set(examined) == set(np.flatnonzero(q0 > -start_overlap.START_SLACK)), "the distance prefilter is sound"
    tol = np.zeros(hits.shape, dtype=bool)
    tol[:, examined] = tol_e
    return hits, new, q0, tol


WIDE = vehicle(PX, PY, 7.0, -2.6, 0.0, "wide", length=4.5, width=2.8)  # a merged van + pedestrian box


def test_wide_box_overlapping_at_start_driving_into_it_collides():
    hits, new, q0, _ = _tolerate([WIDE], _line(5.0, 0.0, 3.0, -0.3))
    assert q0[0] > 0 and hits[0, 0] and new[0, 0]


def test_wide_box_overlapping_at_start_driving_away_or_alongside_is_kept():
    for traj in (_line(5.0, 0.0, 3.0, 0.4), _line(5.0, 0.0, 3.0, 0.0), _line(5.0, 0.0, 0.0, 0.0, yaw=0.0)):
        hits, new, q0, tol = _tolerate([WIDE], traj)
        assert q0[0] > 0 and hits[0, 0], "the plain check rejects it"
        assert not new[0, 0] and tol[0, 0], "the rule keeps it"


def test_obstacle_ahead_not_touching_at_start_is_the_plain_check():
    """No envelope contact at t = 0: every candidate hitting the obstacle later still collides."""
    ahead = vehicle(PX, PY, 20.0, 0.0, 0.0, "ahead")
    rng = np.random.default_rng(1)
    for _ in range(40):
        traj = _line(5.0, 0.0, rng.uniform(0.0, 6.0), rng.uniform(-0.5, 0.5))
        hits, new, q0, tol = _tolerate([ahead, WIDE], traj)
        assert q0[0] < 0
        assert new[0, 0] == hits[0, 0] and not tol[0, 0]


def test_slab_prefilter_never_drops_a_track_inside_the_envelope():
    rng = np.random.default_rng(5)
    obs = [
        Obstacle(
            id=i, kind=str(rng.choice(["vehicle", "pedestrian", "cyclist"])), x=5.0 + rng.uniform(-8, 8),
            y=rng.uniform(-8, 8), yaw=rng.uniform(-np.pi, np.pi), length=rng.uniform(0.4, 6.0),
            width=rng.uniform(0.4, 2.8),
        )
        for i in range(300)
    ]  # fmt: skip
    _, _, q0, _ = _tolerate(obs, _line(5.0, 0.0, 0.0, 0.0, yaw=0.3))  # asserts examined == q0 > -slack
    assert 10 < np.count_nonzero(q0 > 0) < 290


# --------------------------------------------------------------------------- the planner
def _reasons(reply):
    return [(c.mode, c.T, c.d, c.feasible, c.reason) for c in reply.candidates]


def test_planner_ahead_in_lane_rejects_the_same_candidates_as_the_plain_check(monkeypatch):
    opts = PlanOptions(return_candidates=True)
    req = straight_request(v=8.0, obstacles=[vehicle(PX, PY, 30.0, 0.0, 0.0, "ahead")], left=5.25, options=opts)
    got = Planner().plan(req)
    assert got.stats.start_overlaps == {} and got.stats.rejected.get("collision:ahead", 0) > 0
    monkeypatch.setattr(
        "services.planner.core.planner._Context._tolerate_start_overlaps", lambda self, hits, *a, **k: hits
    )
    plain = Planner().plan(req)
    assert _reasons(got) == _reasons(plain)
    assert got.stats.rejected == plain.stats.rejected


@pytest.mark.parametrize("v", [0.0, 3.0])
def test_planner_moves_off_instead_of_stopping_for_good_beside_a_wide_box(v):
    """The perception case of issue #7: a 2.8 m box reaching into the ego's envelope at t = 0."""
    opts = PlanOptions(return_candidates=True)
    req = straight_request(v=v, obstacles=[WIDE], left=5.25, right=-5.25, desired_speed=8.0, options=opts)
    reply = Planner().plan(req)
    assert reply.status == "ok", reply.stats.rejected
    assert reply.stats.start_overlaps.get("wide", 0) > 0
    plain = Planner(PlannerParams(start_overlap_tolerance=-np.inf)).plan(req)  # nothing may deepen: the old check
    assert plain.status == "fallback"
    # The chosen trajectory never gets closer to the box than at t = 0 (capsule distance, independent check).
    tr = reply.trajectory
    ob = tracks_of([WIDE])
    x, y, yaw = (np.asarray(q) for q in (tr.x, tr.y, tr.yaw))
    dist = start_overlap.segment_distance(
        x, y, np.cos(yaw), np.sin(yaw), 1.5, ob.x[0], ob.y[0], ob.cos_yaw[0], ob.sin_yaw[0], 1.5
    )
    assert np.all(dist >= dist[0] - 1e-3)
    # Candidates that steer towards the box (ending right of the lane centre) stay rejected, each for the
    # same reason as under the plain check (collision where no kinematic limit comes first).
    right = [i for i, c in enumerate(reply.candidates) if c.d < -0.5]
    assert right and not any(reply.candidates[i].feasible for i in right)
    assert [reply.candidates[i].reason for i in right] == [plain.candidates[i].reason for i in right]
    assert any(reply.candidates[i].reason == "collision" for i in right)
    assert sum(c.feasible for c in reply.candidates) > 0 == sum(c.feasible for c in plain.candidates)


def test_planner_does_not_close_in_on_a_pedestrian_the_prediction_expects_to_leave():
    """A pedestrian 0.4 m in front of the stopped ego's bumper, predicted to walk away across the lane: moving
    off would keep the predicted distance but close in on the pedestrian should it stop (slow_crossing_pedestrian
    on perception). Against the pose held at t = 0 every candidate gets closer, so the ego waits."""
    ped = Obstacle(id="ped", kind="pedestrian", x=7.9, y=0.0, yaw=np.pi / 2, v=1.4, length=0.5, width=0.5)
    req = straight_request(v=0.0, obstacles=[ped], left=5.25, desired_speed=8.0)
    reply = Planner().plan(req)
    assert "ped" in reply.stats.start_overlaps
    assert reply.status == "fallback" and reply.stats.rejected["collision:ped"] == reply.stats.candidates
    assert max(reply.trajectory.x) - reply.trajectory.x[0] < 1e-6, "the fallback stays put"
    gone = msgspec.structs.replace(ped, y=3.0)  # once it has left the envelope the ego drives off
    assert Planner().plan(msgspec.structs.replace(req, obstacles=[gone])).status == "ok"


# --------------------------------------------------------------------------- cyclists
def _pass_cyclist(gap: float, margin: float | None = None):
    """The ego at 8 m/s passing a cyclist riding at 3 m/s with `gap` m between the boxes' sides (the ego
    keeping the lane centre: only d = 0 sampled)."""
    d = -(0.9 + 0.35 + gap)
    cyc = vehicle(PX, PY, 15.0, d, 3.0, "cyc", kind="cyclist", length=1.8, width=0.7)
    opts = PlanOptions(lateral_offsets=[0.0], speed_offsets=[0.0])
    req = straight_request(v=8.0, obstacles=[cyc], left=5.25, right=-5.25, desired_speed=8.0, options=opts)
    params = PlannerParams() if margin is None else PlannerParams(cyclist_margin=margin)
    return Planner(params).plan(req)


def test_cyclist_passed_at_0_6_m_is_rejected_at_1_5_m_accepted():
    assert _pass_cyclist(0.6, margin=0.0).status == "ok", "without the margin the disks allow 0.6 m"
    close = _pass_cyclist(0.6)
    assert close.status == "fallback" and close.stats.rejected.get("collision:cyc", 0) > 0
    wide = _pass_cyclist(1.5)
    assert wide.status == "ok" and "collision:cyc" not in wide.stats.rejected


def test_side_margins_widen_only_the_disks():
    cyc = vehicle(PX, PY, 15.0, -1.5, 3.0, "cyc", kind="cyclist", length=1.8, width=0.7)
    car = vehicle(PX, PY, 30.0, -1.5, 3.0, "car")
    plain = build_tracks([cyc, car], T, p_min=0.1, disks=3)
    wide = build_tracks([cyc, car], T, p_min=0.1, disks=3, side_margins=[0.75, 0.0])
    np.testing.assert_allclose(wide.disk_radius[0], np.sqrt((0.7 + 1.5) ** 2 / 4 + (1.8 / 6) ** 2))
    assert wide.disk_radius[1] == plain.disk_radius[1]
    np.testing.assert_array_equal(wide.width, plain.width)  # the corridor and gap rules keep the true box
    np.testing.assert_array_equal(wide.disk_offsets, plain.disk_offsets)


def test_margins_go_to_cyclists_and_same_way_moving_vehicles_only():
    """The margins the planner gives (params.py): cyclists; vehicles at 2 m/s or more heading within 45 deg of
    the ego; not oncoming, slow or parked vehicles, pedestrians or static obstacles."""
    obs = [
        vehicle(PX, PY, 15.0, -1.5, 3.0, "cyc", kind="cyclist", length=1.8, width=0.7),
        vehicle(PX, PY, 30.0, 3.5, 13.0, "same_way"),
        vehicle(PX, PY, 30.0, 3.5, 13.0, "oncoming", oncoming=True),
        vehicle(PX, PY, 40.0, -3.0, 1.0, "creeping"),
        vehicle(PX, PY, 50.0, -3.0, 0.0, "parked"),
        vehicle(PX, PY, 60.0, 5.0, 1.4, "ped", kind="pedestrian", length=0.5, width=0.5),
    ]
    got = side_margins(obs, (0.0, 0.0, 0.0), cyclist=0.75, vehicle=0.5, vehicle_speed=2.0)
    assert got == [0.75, 0.5, 0.0, 0.0, 0.0, 0.0]
    assert side_margins(obs, (200.0, 0.0, np.pi), cyclist=0.75, vehicle=0.5, vehicle_speed=2.0)[1:3] == [0.0, 0.5]
    assert side_margins(obs, (31.0, 0.0, 0.0), cyclist=0.75, vehicle=0.5, vehicle_speed=2.0)[1] == 0.0, "drawn level"


def test_recorded_perception_request_stuck_beside_a_merged_box_moves_off():
    """A request recorded in `paas eval --in-process pedestrian_behind_parked_car --seeds 1` before the rule: the
    ego stopped beside trk-1, a 4.5 x 2.8 m box merged from the van and the child; every candidate slid a disk
    past one of the box's (432 of 432 collided) and the ego stayed stopped until the route timed out."""
    req = msgspec.json.decode(RECORDED.read_bytes(), type=PlanRequest)
    plain = Planner(PlannerParams(start_overlap_tolerance=-np.inf)).plan(req)
    assert plain.status == "fallback" and plain.stats.rejected["collision:trk-1"] == plain.stats.candidates
    reply = Planner().plan(req)
    assert reply.status == "ok" and reply.stats.start_overlaps.get("trk-1", 0) > 0
    assert "collision:trk-1" in reply.stats.rejected, "candidates getting closer still collide"
    ob = build_tracks([o for o in req.obstacles if o.id == "trk-1"], T, p_min=0.1, disks=3)
    tr = reply.trajectory
    x, y, yaw = (np.asarray(q) for q in (tr.x, tr.y, tr.yaw))
    dist = start_overlap.segment_distance(
        x, y, np.cos(yaw), np.sin(yaw), 1.5, ob.x[0], ob.y[0], ob.cos_yaw[0], ob.sin_yaw[0], 1.5 * ob.length[0] / 4.5
    )
    assert np.all(dist >= dist[0] - 1e-3), "the plan never gets closer to the box than at t = 0"
