"""NPC vehicles: IDM following, red lights, stop signs, scripted behaviours and the junction rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from paas.maps import LaneKey
from services.simulator.world.geometry import overlapping_pairs
from services.simulator.world.lights import GREEN, RED, LightController
from services.simulator.world.network import network_for
from services.simulator.world.traffic import CUT_IN, HARD_BRAKE, PARKED, DriverRanges, EgoView, Traffic, VehicleSpec
from services.simulator.world.world import World

DT = 0.05
FAR_EGO = EgoView(x=1e6, y=1e6, yaw=0.0, v=0.0)
NO_PEDS = np.zeros(0)


def run(tr: Traffic, lights: LightController, seconds: float, t0: float = 0.0, ego: EgoView = FAR_EGO, log=None):
    t = t0
    for _ in range(round(seconds / DT)):
        tr.step(t, DT, ego, lights, NO_PEDS, NO_PEDS)
        t = round(t + DT, 9)
        lights.update(t)
        if log is not None:
            log(t)
    return t


def test_idm_following_converges_to_the_equilibrium_gap(straight_map):
    net = network_for(straight_map)
    lane = net.index[LaneKey("1", 0, -1)]
    rng = np.random.default_rng(0)
    specs = [
        VehicleSpec("lead", lane, 300.0, v=10.0, speed=10.0, random_driver=False),
        VehicleSpec("follower", lane, 240.0, v=10.0, speed=15.0, random_driver=False),
    ]
    tr = Traffic(net, rng, specs)
    run(tr, LightController(net, rng), 60.0)
    r = DriverRanges()
    mid = lambda pair: 0.5 * (pair[0] + pair[1])  # noqa: E731
    s0, T = mid(r.min_gap), mid(r.time_gap)
    expected = (s0 + 10.0 * T) / math.sqrt(1.0 - (10.0 / 15.0) ** 4)
    gap = tr.s[0] - tr.s[1] - 4.5
    assert abs(gap - expected) < 0.3
    assert abs(tr.v[1] - 10.0) < 0.05
    assert abs(tr.v[0] - 10.0) < 1e-9


def test_idm_stops_behind_a_standing_vehicle_at_the_minimum_gap(straight_map):
    net = network_for(straight_map)
    lane = net.index[LaneKey("1", 0, -1)]
    rng = np.random.default_rng(0)
    specs = [
        VehicleSpec("parked", lane, 200.0, behaviour=PARKED, random_driver=False),
        VehicleSpec("car", lane, 100.0, v=12.0, speed=12.0, random_driver=False),
    ]
    tr = Traffic(net, rng, specs)
    run(tr, LightController(net, rng), 40.0)
    gap = tr.s[0] - tr.s[1] - 4.5
    assert tr.v[1] < 0.05
    assert 0.5 * (DriverRanges().min_gap[0] + DriverRanges().min_gap[1]) - 0.1 < gap < 4.0
    assert tr.a.min() >= -9.0


def _town01_light_setup(town):
    net = network_for(town("Town01"))
    rng = np.random.default_rng(0)
    lights = LightController(net, rng)
    approach = net.index[LaneKey("1", 0, 1)]  # eastbound towards the T-junction at x = 338
    conn = net.index[LaneKey("41", 0, 1)]  # straight on across it
    return net, rng, lights, approach, conn


def test_npc_stops_at_the_red_light_and_goes_on_green(town):
    net, rng, lights, approach, conn = _town01_light_setup(town)
    li = int(lights.light_of_lane[conn])
    lights.set_state(li, "red", now=0.0)  # red for 13 s (the cross group's green + yellow)
    spec = VehicleSpec("car", approach, net.length[approach] - 60.0, v=8.0, speed=8.0, random_driver=False)
    spec.route = [conn]
    tr = Traffic(net, rng, [spec])
    line = net.length[approach]
    states = []
    t = run(
        tr, lights, 12.5, log=lambda t: states.append((t, int(lights.state[li]), tr.s[0], tr.v[0], int(tr.lane[0])))
    )
    assert all(st == RED for _, st, *_ in states)
    front = tr.s[0] + 2.25
    assert tr.lane[0] == approach and tr.v[0] < 0.05
    assert line - 4.0 < front <= line  # stopped just before the stop line
    run(
        tr,
        lights,
        6.0,
        t0=t,
        log=lambda t: states.append((t, int(lights.state[li]), tr.s[0], tr.v[0], int(tr.lane[0]))),
    )
    green_at = next(t for t, st, *_ in states if st == GREEN)
    entered = next(t for t, _, _, _, lane in states if lane == conn)
    assert 13.0 - 0.06 <= green_at <= 13.0 + 0.06
    assert green_at < entered < green_at + 4.0


def test_yellow_stops_when_comfortable_and_goes_when_not(town):
    net, rng, lights, approach, conn = _town01_light_setup(town)
    li = int(lights.light_of_lane[conn])
    lights.set_state(li, "yellow", now=0.0)
    line = net.length[approach]
    far = VehicleSpec("far", approach, line - 50.0, v=8.0, speed=8.0, random_driver=False, route=[conn])
    near = VehicleSpec("near", approach, line - 6.0, v=8.0, speed=8.0, random_driver=False, route=[conn])
    tr = Traffic(net, rng, [far, near])
    run(tr, lights, 2.5)
    assert tr.lane[1] != approach  # too close to stop: went through on yellow
    assert tr.lane[0] == approach and tr.s[0] + 2.25 <= line


def test_npc_comes_to_a_full_stop_at_a_stop_sign(town):
    net = network_for(town("Town07"))
    rng = np.random.default_rng(0)
    approach = net.index[LaneKey("37", 0, 1)]  # northbound into the all-way stop at (-150, 35)
    conn = net.index[LaneKey("188", 0, 1)]
    assert net.sign[conn] == 1
    spec = VehicleSpec("car", approach, max(net.length[approach] - 35.0, 1.0), v=8.0, speed=8.0, random_driver=False)
    spec.route = [conn]
    tr = Traffic(net, rng, [spec])
    log = []
    run(tr, LightController(net, rng), 15.0, log=lambda t: log.append((t, int(tr.lane[0]), tr.s[0], tr.v[0])))
    before = [(t, s, v) for t, lane, s, v in log if lane == approach]
    entered = next(t for t, lane, _, _ in log if lane == conn)
    standing = [t for t, s, v in before if v < 0.3 and net.length[approach] - (s + 2.25) < 4.0]
    assert standing and standing[-1] - standing[0] >= 0.95
    assert entered > standing[0] + 1.0


def test_hard_brake_script_brakes_holds_and_resumes(straight_map):
    net = network_for(straight_map)
    lane = net.index[LaneKey("1", 0, -1)]
    rng = np.random.default_rng(0)
    specs = [
        VehicleSpec(
            "braker", lane, 100.0, v=10.0, speed=10.0, behaviour=HARD_BRAKE, decel=7.0, hold=2.0, random_driver=False
        ),
    ]
    tr = Traffic(net, rng, specs)
    lights = LightController(net, rng)
    run(tr, lights, 1.0)
    tr.trigger(0, 1.0)
    speeds = []
    run(tr, lights, 6.0, t0=1.0, log=lambda t: speeds.append((t, tr.v[0], tr.a[0])))
    decel = [a for _, v, a in speeds if v > 0.5][:20]
    assert all(abs(a + 7.0) < 1e-9 for a in decel)
    stop = next(t for t, v, _ in speeds if v == 0.0)
    assert 1.0 + 10.0 / 7.0 - 0.1 < stop < 1.0 + 10.0 / 7.0 + 0.1
    moving_again = next(t for t, v, _ in speeds if t > stop and v > 0.0)
    assert 1.9 < moving_again - stop < 2.2
    # No lane to cut into here: the lane to the left runs the other way.
    assert net.adjacent(lane, +1) is None


def test_cut_in_changes_lane_smoothly(town):
    net = network_for(town("Town04"))
    rng = np.random.default_rng(0)
    src = net.index[LaneKey("45", 0, -1)]
    dst = net.adjacent(src, -1)
    assert dst == net.index[LaneKey("45", 0, -2)]
    spec = VehicleSpec(
        "cutter", src, 50.0, v=12.0, speed=12.0, behaviour=CUT_IN, side=-1, duration=2.5, random_driver=False
    )
    tr = Traffic(net, rng, [spec])
    lights = LightController(net, rng)
    before = (float(tr.x[0]), float(tr.y[0]))
    tr.trigger(0, 0.0)
    assert tr.lane[0] == dst
    offsets, points = [], []

    def log(_t):
        offsets.append(net.project(dst, float(tr.x[0]), float(tr.y[0]))[1])
        points.append((float(tr.x[0]), float(tr.y[0])))

    run(tr, lights, 3.0, log=log)
    assert offsets[0] > 3.0  # starts in its old lane, 3.5 m to the left of the new one
    assert math.dist(before, points[0]) < 12.0 * DT + 0.05  # no jump when the manoeuvre starts
    assert np.all(np.diff(np.abs(offsets[:50])) <= 1e-6)  # moves over monotonically
    assert abs(offsets[-1]) < 0.2


@pytest.mark.parametrize(
    ("town_name", "junction", "seed"),
    [("Town10HD", "189", 3), ("Town07", "169", 5), ("Town01", "26", 2)],
)
def test_busy_junction_has_no_npc_collisions_for_60_s(town, make_scenario, town_name, junction, seed):
    rm = town(town_name)
    net = network_for(rm)
    conns = [int(c) for c in net.connectors if net.junction[c] == junction]
    cx = float(np.mean([net.X[net.start[c]] for c in conns]))
    cy = float(np.mean([net.Y[net.start[c]] for c in conns]))
    # The ego stands on a lane far away, out of the traffic.
    spawnable = np.nonzero(net.spawnable)[0]
    lane = int(spawnable[np.argmax(np.hypot(net.X[net.start[spawnable]] - cx, net.Y[net.start[spawnable]] - cy))])
    x, y, h, _ = net.pose(lane, 5.0)
    gx, gy, _, _ = net.pose(lane, float(net.length[lane]) - 2.0)
    sc = make_scenario(town_name, (x, y, h), (gx, gy), vehicles=45, around=(cx, cy), radius=80.0)
    world = World.from_scenario(sc, seed=seed)
    tr = world.traffic
    assert tr.n >= 20
    crossed: set[str] = set()
    for _ in range(int(60.0 / DT)):
        world.step(DT)
        pairs = overlapping_pairs(tr.x, tr.y, tr.yaw, tr.length, tr.width, margin=0.05)
        assert not pairs, f"t={world.time}: overlapping NPCs {[(tr.ids[a], tr.ids[b]) for a, b in pairs]}"
        on = np.isin(tr.lane, conns)
        crossed.update(tr.ids[i] for i in np.nonzero(on)[0])
    assert len(crossed) >= 10  # traffic flows: no gridlock
