"""Cyclists in the simulated traffic: right part of the lane, desired speed, cars following them at an
IDM gap, lights, determinism and isolation of their random draws, ground truth, LiDAR and camera."""

from __future__ import annotations

import dataclasses
import math

import msgspec
import numpy as np
import pytest

from services.simulator.world.lane_change import idm
from services.simulator.world.network import network_for
from services.simulator.world.scenario import ScenarioError, TrafficSpec, VehicleActor, load_scenario, parse_scenario
from services.simulator.world.traffic import (
    CYCLIST_SIZE,
    KEEP_EDGE,
    CyclistRanges,
    Traffic,
    VehicleSpec,
)
from tests.support.roads import straight_road_xodr
from tests.support.traffic import IDENTICAL_DRIVERS, drive_traffic

DT = 0.05
CAR = IDENTICAL_DRIVERS
L, W, H = CYCLIST_SIZE


def _bike(id_="bike", s=20.0, v=3.0, **kw) -> VehicleSpec:
    return VehicleSpec(id=id_, lane=kw.pop("lane"), s=s, v=v, length=L, width=W, height=H, cyclist=True, **kw)


def _run(tr, net, seconds, each=None):
    return drive_traffic(tr, net, seconds, each, dt=DT)


@pytest.fixture(scope="module")
def net(straight_map):
    return network_for(straight_map)


@pytest.fixture(scope="module")
def east(net):
    """The eastbound driving lane (-1) of the straight road: centre y = -1.75, 3.5 m wide."""
    return next(i for i, k in enumerate(net.keys) if k.lane == -1 and net.kind[i] == 0)


def test_a_cyclist_rides_the_right_part_of_its_lane_at_its_desired_speed(net, east):
    tr = Traffic(net, np.random.default_rng(4), [_bike(lane=east)])
    cr = CyclistRanges()
    v0, keep, amp = float(tr.bike_speed[0]), float(tr.keep[0]), float(tr.wander_amp[0])
    assert cr.speed[0] <= v0 <= cr.speed[1] and cr.keep[0] <= keep <= cr.keep[1] and cr.wander[0] <= amp
    assert v0 < net.speed_limit[east]  # its own speed, not a factor of the limit
    speeds, offsets = [], []

    def log(t):
        speeds.append(float(tr.v[0]))
        offsets.append(float(tr.d[0]))
        # The pose is the lane centre (y = -1.75 on this straight road) shifted by d to the left.
        assert tr.y[0] == pytest.approx(-1.75 + tr.d[0], abs=1e-9)
        assert tr.yaw[0] == pytest.approx(0.0, abs=1e-12)

    t = _run(tr, net, 40.0, log)
    assert speeds[-1] == pytest.approx(v0, abs=0.05)
    assert max(speeds) <= v0 + 1e-9
    # d = -min(keep, w/2 - W/2 - edge - amp) + amp sin(omega t + phase): right of the centre, inside the lane.
    room = 0.5 * 3.5 - 0.5 * W - KEEP_EDGE - amp
    expect = -min(keep, room) + amp * math.sin(tr.wander_w[0] * t + tr.wander_phase[0])
    assert offsets[-1] == pytest.approx(expect, abs=1e-12)
    assert max(offsets) < -0.5
    assert min(offsets) - 0.5 * W >= -0.5 * 3.5 + KEEP_EDGE - 1e-9


def test_a_car_behind_a_cyclist_follows_it_at_the_idm_gap_without_overlap(net, east):
    car = VehicleSpec(id="car", lane=east, s=5.0, v=10.0)
    bike = _bike(lane=east, s=60.0, v=4.5)
    tr = Traffic(net, np.random.default_rng(2), [car, bike], ranges=CAR)
    gaps, leads = [], []

    def log(t):
        gaps.append(float(tr.s[1] - tr.s[0] - 0.5 * (tr.length[0] + tr.length[1])))
        leads.append(int(tr.diag["lead"][0]))

    _run(tr, net, 60.0, log)
    vb = float(tr.v[1])
    assert vb == pytest.approx(float(tr.bike_speed[1]), abs=0.05)
    assert min(gaps) > 2.0  # never closer than the car's minimum gap s0, let alone overlapping
    assert set(leads[-100:]) == {1}  # the cyclist is the car's IDM leader
    assert float(tr.v[0]) == pytest.approx(vb, abs=0.05)
    # Steady state: IDM's equilibrium gap s_e = (s0 + v T) / sqrt(1 - (v / v0)^4), with v0 the lane limit.
    v0 = float(net.speed_limit[east])
    s_e = (2.0 + vb * 1.4) / math.sqrt(1.0 - (vb / v0) ** 4)
    assert gaps[-1] == pytest.approx(s_e, rel=0.03)
    acc = idm(np.array([vb]), v0, np.array([gaps[-1]]), vb, 2.0, 3.0, 2.0, 1.4)[0]
    assert abs(acc) < 0.05


_TWO_LANES = straight_road_xodr(1500, name="twolane")


def test_on_a_two_lane_road_a_car_passes_the_cyclist_by_a_lane_change():
    from paas.maps import LaneKey, RoadMap, parse_xodr
    from services.simulator.world.geometry import overlapping_pairs

    net2 = network_for(RoadMap(parse_xodr(_TWO_LANES)))
    right = net2.index[LaneKey("1", 0, -2)]
    car = VehicleSpec(id="car", lane=right, s=10.0, v=8.0)
    bike = _bike(lane=right, s=60.0, v=4.5)
    tr = Traffic(net2, np.random.default_rng(5), [car, bike], ranges=CAR, lane_changes=True)
    hits = []
    _run(tr, net2, 40.0, lambda t: hits.extend(overlapping_pairs(tr.x, tr.y, tr.yaw, tr.length, tr.width)))
    assert tr.lane_changes >= 1 and tr.ids[0] == "car" and tr.x[0] > tr.x[1] + 10.0
    assert not hits
    assert int(tr.lane[1]) == right and tr.d[1] < -0.5  # the cyclist kept its lane's right part


def test_cyclists_do_not_change_lanes_and_scripted_ones_take_the_midpoints(net, east):
    tr = Traffic(net, np.random.default_rng(0), [_bike(lane=east, random_driver=False)], lane_changes=True)
    cr = CyclistRanges()
    assert not tr.lc_enabled[0]
    assert tr.bike_speed[0] == pytest.approx(0.5 * sum(cr.speed))
    assert tr.keep[0] == pytest.approx(0.5 * sum(cr.keep))
    assert tr.amax[0] == pytest.approx(0.5 * sum(cr.accel))
    held = Traffic(net, np.random.default_rng(0), [_bike(lane=east, d=0.4, keep_right=False)])
    _run(held, net, 1.0)
    assert abs(held.d[0] - 0.4) <= held.wander_amp[0] + 1e-12  # an explicit offset instead of keeping right


def test_a_cyclist_stops_for_the_red_light_and_goes_on_green(town):
    from services.simulator.world.world import World

    town("Town01")
    sc = load_scenario("red_light_queue")  # the ego's approach is red for the first 13 s
    bike = VehicleActor(
        id="bike", route_s=28.0, speed=5.0, initial_speed=4.0, route="ego", length=L, width=W, height=H,
        kind="cyclist", keep_right=True,
    )  # fmt: skip
    w = World(dataclasses.replace(sc, vehicles=(bike,), traffic=TrafficSpec()), seed=1)
    tr, net = w.traffic, w.net
    i = tr.index_of("bike")
    lane0 = int(tr.lane[i])
    while w.time < 12.5:
        w.step()
        assert not net.in_junction[tr.lane[i]]
    assert tr.v[i] < 0.1 and int(tr.lane[i]) == lane0
    front_gap = net.length[lane0] - tr.s[i] - 0.5 * L
    assert 0.0 < front_gap < 3.0  # at the stop line
    while w.time < 25.0:
        w.step()
    assert tr.v[i] > 3.0 and int(tr.lane[i]) != lane0  # through the junction on green


def _gt_bytes(sc, seed: int, ticks: int) -> list[bytes]:
    from services.simulator.world.world import World

    w = World(sc, seed=seed)
    enc = msgspec.msgpack.Encoder()
    out = [enc.encode(w.ground_truth("t"))]
    for _ in range(ticks):
        w.step()
        out.append(enc.encode(w.ground_truth("t")))
    return out


def test_cyclist_scenario_is_deterministic_and_has_cyclists_in_the_ground_truth(town):
    town("Town01")
    sc = load_scenario("cyclist_ahead")
    assert sc.traffic.cyclists == 5 and sc.vehicles[0].kind == "cyclist" and sc.vehicles[0].keep_right
    a, b = _gt_bytes(sc, 1, 120), _gt_bytes(sc, 1, 120)
    assert a == b
    c = _gt_bytes(sc, 2, 120)
    assert a[0] != c[0]
    gt = msgspec.msgpack.decode(a[-1])
    bikes = [x for x in gt["actors"] if x["kind"] == "cyclist"]
    assert len(bikes) == 6
    assert all((x["length"], x["width"], x["height"]) == (L, W, H) for x in bikes)
    assert all(3.0 <= x["v"] <= 6.5 for x in bikes)


def test_cyclists_draw_from_their_own_generator(town):
    """Adding cyclists leaves the main generator's draws (cars, pedestrians, lights) as they were, so
    a scenario with `cyclists: 0` and no cyclist actor is the run it was before cyclists existed."""
    from services.simulator.world.world import World

    town("Town01")
    sc = load_scenario("cyclist_ahead")
    plain = dataclasses.replace(sc, vehicles=(), traffic=dataclasses.replace(sc.traffic, cyclists=0))
    more = dataclasses.replace(plain, traffic=dataclasses.replace(plain.traffic, cyclists=8))
    w0, w1 = World(plain, seed=3), World(more, seed=3)
    assert w0.rng.bit_generator.state == w1.rng.bit_generator.state
    t0, t1 = w0.traffic, w1.traffic
    assert not t0.cyclist.any() and t1.cyclist.sum() >= 6
    cars = ~t1.cyclist
    assert t1.ids[: t0.n] == t0.ids and not t1.cyclist[: t0.n].any()
    for name in ("s", "lane", "v", "factor", "T", "s0", "amax", "bcomf", "wander_phase", "politeness", "lc_ready"):
        np.testing.assert_array_equal(getattr(t1, name)[cars], getattr(t0, name), err_msg=name)
    np.testing.assert_array_equal(t1.R[cars], t0.R)
    np.testing.assert_array_equal(w0.peds.x, w1.peds.x)
    for _ in range(100):
        w0.step()
        w1.step()
    # Pedestrians do not react to vehicles: with their draws untouched they walk exactly as before.
    np.testing.assert_array_equal(w0.peds.x, w1.peds.x)
    np.testing.assert_array_equal(w0.peds.y, w1.peds.y)


def test_lidar_returns_on_a_cyclist_carry_its_label_and_kind(town):
    from services.perception.bench import truths
    from services.simulator.sensors.lidar import REFLECTIVITY, Lidar, LidarConfig, actor_boxes
    from services.simulator.world.buildings import statics_for
    from services.simulator.world.world import World

    town("Town01")
    w = World(load_scenario("cyclist_ahead"), seed=1)
    boxes, ids, kinds = actor_boxes(w)
    j = ids.index("cyclist")
    assert kinds[j] == "cyclist" and boxes.reflectivity[j] == REFLECTIVITY["cyclist"]
    assert (boxes.height[j], boxes.width[j]) == (H, W)
    assert {k for k, i in zip(kinds, ids, strict=True) if i.startswith("npc")} == {"vehicle"}
    scan = Lidar(LidarConfig(), statics_for(w.roadmap), seed=1).scan_world(w)
    mine = scan.label == j
    assert mine.sum() >= 20  # 25 m ahead, fully visible
    assert scan.kinds[j] == "cyclist"
    # Its returns lie within its box (sensor frame -> map frame at the ego's pose) and reach a rider's height.
    gt = w.ground_truth()
    e, a = gt.ego, next(x for x in gt.actors if x.id == "cyclist")
    p = scan.points[mine]
    c, s = math.cos(e.yaw), math.sin(e.yaw)
    mx, my = e.x + c * p[:, 0] - s * p[:, 1], e.y + s * p[:, 0] + c * p[:, 1]
    ca, sa = math.cos(a.yaw), math.sin(a.yaw)
    lon, lat = (mx - a.x) * ca + (my - a.y) * sa, -(mx - a.x) * sa + (my - a.y) * ca
    assert np.abs(lon).max() <= 0.5 * L + 0.1 and np.abs(lat).max() <= 0.5 * W + 0.1
    body, _ = truths(gt, scan, 70.0)
    t = next(x for x in body if x.id == "cyclist")
    assert t.kind == "cyclist" and t.points == int(mine.sum())


def test_the_camera_draws_a_cyclist_in_its_colour(town):
    from services.simulator.sensors.camera import COLOURS, Camera, CameraConfig
    from services.simulator.world.world import World

    town("Town01")
    w = World(load_scenario("cyclist_ahead"), seed=1)
    cam = Camera(CameraConfig(width=320, height=180))
    img = cam.render_world(w).astype(int)
    r, g, b = COLOURS["cyclist"]
    # Shaded faces keep the hue: blue and red well above green, as nothing else in the scene has.
    purple = (img[..., 2] > img[..., 1] + 30) & (img[..., 0] > img[..., 1] + 20)
    assert b > g + 30 and r > g + 20 and purple.sum() >= 10


def test_scenario_files_take_cyclists(scenario_text):
    sc = parse_scenario(
        scenario_text(
            """\
            traffic: {cyclists: 3}
            actors:
              - {id: b, type: cyclist, route_s: 20}
              - {id: c, type: cyclist, route_s: 40, offset: 0.5, speed: 6.0, behaviour: hard_brake, trigger: {time: 3}}
            """
        )
    )
    b, c = sc.vehicles
    assert sc.traffic.cyclists == 3 and parse_scenario(scenario_text()).traffic.cyclists == 0
    assert (b.kind, b.keep_right, b.speed, b.length, b.width, b.height) == ("cyclist", True, 5.0, L, W, H)
    assert (c.keep_right, c.offset, c.speed) == (False, 0.5, 6.0)
    with pytest.raises(ScenarioError, match=r"x.yaml:8: actors\[0\].behaviour: must be one of drive, hard_brake"):
        parse_scenario(scenario_text("actors:\n  - {id: b, type: cyclist, route_s: 20, behaviour: parked}\n"), "x.yaml")
    with pytest.raises(ScenarioError, match=r"traffic.cyclists: must be within 0..500"):
        parse_scenario(scenario_text("traffic: {cyclists: -1}\n"))


def test_cyclist_ap_is_scored_at_iou_0_3_and_at_kittis_0_5():
    from schemas.perception import DetectedObject
    from services.perception.bench import DetectionScores
    from services.perception.boxes import bev_iou
    from services.perception.scoring import Truth

    truth = Truth("b", "cyclist", 10.0, 0.0, 0.0, L, W, 40, 10.0)
    det = DetectedObject(kind="cyclist", confidence=0.9, x=10.3, y=0.15, yaw=0.0, length=L, width=W, height=H)
    iou = bev_iou((det.x, det.y, det.yaw, det.length, det.width), (truth.x, truth.y, truth.yaw, L, W))
    assert 0.3 < iou < 0.5
    scores = DetectionScores()
    scores.add([det], [truth])
    assert scores.score.ap("cyclist") == pytest.approx(1.0)  # a hit at IoU 0.3
    assert scores.strict.ap("cyclist") == 0.0  # a miss (and a false positive) at 0.5
    assert scores.strict.ap("vehicle") != scores.strict.ap("vehicle")  # no vehicles: nan, thresholds untouched


def test_running_into_the_cyclist_is_scored_as_a_vehicle_collision(town, follow):
    from services.simulator.run import SimRun

    town("Town01")
    run = SimRun(load_scenario("cyclist_ahead"), 1, session="t")
    while run.world.time < 12.0 and not run.finished:
        run.advance(follow(run.world, 10.0))  # blind to the cyclist 25 m ahead at 5 m/s
    hits = [i for i in run.keeper.metrics().infractions if i.actor == "cyclist"]
    assert hits and {i.kind for i in hits} == {"collision_vehicle"} and hits[0].penalty == pytest.approx(0.60)
