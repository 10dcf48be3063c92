"""NPC lane changes (MOBIL): the equations, passing a slow leader, refusing unsafe gaps, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from paas.maps import LaneKey, RoadMap, parse_xodr
from services.simulator.world.geometry import overlapping_pairs
from services.simulator.world.lane_change import LaneChangeParams, idm, mobil, neighbours
from services.simulator.world.network import network_for
from services.simulator.world.traffic import Traffic, VehicleSpec
from tests.support.roads import straight_road_xodr
from tests.support.traffic import IDENTICAL_DRIVERS, drive_traffic

DT = 0.05

_TWO_LANES = straight_road_xodr(1500, left_lanes=2, name="twolane")

FIXED = IDENTICAL_DRIVERS
LCP = LaneChangeParams(politeness=(0.3, 0.3), threshold=(0.2, 0.2), duration=(4.0, 4.0))


@pytest.fixture(scope="module")
def net():
    return network_for(RoadMap(parse_xodr(_TWO_LANES)))


def _traffic(net, specs, seed=0, **kw):
    return Traffic(net, np.random.default_rng(seed), specs, ranges=FIXED, lane_changes=True, lane_change=LCP, **kw)


def _run(tr, net, seconds, each=None):
    return drive_traffic(tr, net, seconds, each, dt=DT)


def test_idm_equation_by_hand():
    # a [1 - (v/v0)^4 - (s*/s)^2], s* = s0 + v T + v dv / (2 sqrt(a b)).
    v, v0, gap, vl, a, b, s0, T = 10.0, 15.0, 20.0, 8.0, 2.0, 3.0, 2.0, 1.5
    sstar = s0 + v * T + v * (v - vl) / (2.0 * math.sqrt(a * b))
    expected = a * (1.0 - (v / v0) ** 4 - (sstar / gap) ** 2)
    assert idm(np.array([v]), v0, np.array([gap]), vl, a, b, s0, T)[0] == pytest.approx(expected, rel=1e-12)
    assert idm(np.array([v]), v0, np.array([np.inf]), 0.0, a, b, s0, T)[0] == pytest.approx(a * (1 - (v / v0) ** 4))


def test_mobil_incentive_and_safety_by_hand():
    par = (np.array([2.0]), np.array([3.0]), np.array([2.0]), np.array([1.4]))
    one = lambda x: np.array([float(x)])  # noqa: E731
    args = dict(
        v_c=one(10.0),
        v0_c=one(14.0),
        par_c=par,
        a_c=idm(one(10.0), 14.0, one(12.0), 5.0, *par),
        gap_new_lead=one(60.0),
        v_new_lead=one(12.0),
        gap_new_follow=one(25.0),
        v_new_follow=one(11.0),
        v0_new_follow=one(14.0),
        par_new_follow=par,
        gap_follow_lead=one(25.0 + 4.5 + 60.0),
        gap_old_follow=one(np.inf),
        v_old_follow=one(0.0),
        v0_old_follow=one(14.0),
        par_old_follow=par,
        gap_old_lead=one(12.0),
        v_old_lead=one(5.0),
        length_c=one(4.5),
        politeness=one(0.3),
        threshold=one(0.2),
        bias=one(0.0),
        safe_decel=one(4.0),
    )
    margin, safe = mobil(**args)
    at_c = idm(one(10.0), 14.0, one(60.0), 12.0, *par)
    at_n = idm(one(11.0), 14.0, one(25.0), 10.0, *par)
    a_n = idm(one(11.0), 14.0, one(89.5), 12.0, *par)
    expected = at_c - args["a_c"] + 0.3 * (at_n - a_n) - 0.2
    assert margin[0] == pytest.approx(expected[0], rel=1e-12)
    assert margin[0] > 0 and safe[0]
    # The same change with the new follower right behind, fast: unsafe.
    margin, safe = mobil(**{**args, "gap_new_follow": one(3.0), "v_new_follow": one(14.0)})
    assert not safe[0]


def test_neighbours_look_one_lane_further(net):
    lane = net.index[LaneKey("1", 0, -2)]
    o_lane = np.array([lane, lane])
    o_s = np.array([100.0, 200.0])
    skey = o_lane * 1e5 + o_s
    order = np.argsort(skey)
    ahead, d_a, behind, d_b = neighbours(
        order, skey[order], o_lane, o_s, np.array([lane]), np.array([150.0]), net.succ0, net.pred0, net.length
    )
    assert (ahead[0], d_a[0], behind[0], d_b[0]) == (1, 50.0, 0, 50.0)


def _pass_specs(net):
    right = net.index[LaneKey("1", 0, -1)]
    return right, [
        VehicleSpec("slow", right, 200.0, v=5.0, speed=5.0, random_driver=False),
        VehicleSpec("car", right, 150.0, v=10.0),
    ]


def test_follower_of_a_slow_leader_changes_lane_smoothly_and_passes(net):
    right, specs = _pass_specs(net)
    left = net.index[LaneKey("1", 0, -2)]
    tr = _traffic(net, specs)
    y, yaw, hits = [], [], []

    def log(t):
        y.append(float(tr.y[1]))
        yaw.append(float(tr.yaw[1]))
        hits.extend(overlapping_pairs(tr.x, tr.y, tr.yaw, tr.length, tr.width))

    _run(tr, net, 40.0, log)
    assert tr.lane_changes >= 1
    # It passed the slow car (and did not respawn: same id).
    assert tr.ids[1] == "car" and tr.x[1] > tr.x[0] + 10.0
    # Smooth: the centre moves sideways by at most ~0.1 m per tick and the whole move takes ~4 s.
    y = np.array(y)
    assert np.max(np.abs(np.diff(y))) < 0.1
    moving = np.abs(np.diff(y)) > 1e-4
    first = np.argmax(moving)
    assert abs(y[first] - (-1.75)) < 0.05  # it started at its lane centre (eastbound lanes are at y < 0)
    # The boxes never touch (the pass is side by side, 3.5 m apart).
    assert not hits
    assert abs(max(np.abs(yaw))) < 0.2
    # The changer ends in the other lane or back behind the slow car after passing, on a lane centre.
    assert tr.lane[1] in (left, right) and abs(tr.d[1]) < 0.05


def test_no_change_into_an_unsafe_gap(net):
    _, specs = _pass_specs(net)
    left = net.index[LaneKey("1", 0, -2)]
    # Control: with the target lane free the car changes within its first decisions.
    tr = _traffic(net, specs)
    tr.lc_ready[:] = 0.0
    _run(tr, net, 1.0)
    assert tr.lane_changes == 1 and tr.lane[1] == left
    # A fast car in the target lane 7 m behind (2.5 m bumper to bumper) would have to brake far harder
    # than b_safe: no change while it is there; once it has passed, the change goes behind it.
    specs.append(VehicleSpec("fast", left, 143.0, v=11.0, speed=11.0, random_driver=False))
    tr = _traffic(net, specs)
    tr.lc_ready[:] = 0.0
    when = []
    _run(tr, net, 20.0, lambda t: when.append(t) if tr.lane_changes and not when else None)
    assert when, "it changes once the gap is safe"
    assert tr.s[2] > tr.s[1]
    # At the change the fast car was ahead of the changer (never beside or just behind it).
    tr2 = _traffic(net, specs)
    tr2.lc_ready[:] = 0.0
    _run(tr2, net, when[0] - DT)
    assert tr2.lane_changes == 0
    assert tr2.s[2] - tr2.s[1] > 4.5 + 2.0


def test_lane_changes_are_deterministic_and_switchable(net):
    def run(seed, enabled=True):
        right, specs = _pass_specs(net)
        specs += [VehicleSpec(f"npc-{k}", right, 20.0 + 15.0 * k, v=8.0) for k in range(6)]
        tr = Traffic(net, np.random.default_rng(seed), specs, lane_changes=enabled)
        out = []
        _run(tr, net, 30.0, lambda t: out.append(np.concatenate((tr.x, tr.y, tr.yaw, tr.v))))
        return np.array(out), tr.lane_changes

    a, na = run(3)
    b, nb = run(3)
    assert na == nb and na > 0
    assert np.array_equal(a, b)
    off, n_off = run(3, enabled=False)
    assert n_off == 0
    assert not np.array_equal(a, off)


def test_scenario_files_switch_lane_changes(scenario_text):
    from services.simulator.world.scenario import ScenarioError, parse_scenario

    assert parse_scenario(scenario_text(), "a.yaml").traffic.lane_changes is True
    off = parse_scenario(scenario_text("traffic: {vehicles: 3, lane_changes: false}\n"), "b.yaml")
    assert off.traffic.lane_changes is False
    with pytest.raises(ScenarioError, match=r"c.yaml:7: traffic.lane_changes: expected true or false"):
        parse_scenario(scenario_text("traffic: {lane_changes: often}\n"), "c.yaml")


def test_town_world_with_lane_changes_is_bit_identical(town):
    import msgspec

    from services.simulator.world.scenario import load_scenario
    from services.simulator.world.world import World

    town("Town10HD")
    sc = load_scenario("long_route_mixed")

    def run():
        w = World.from_scenario(sc, seed=1)
        enc = msgspec.msgpack.Encoder()
        out = []
        for _ in range(500):
            w.step()
            out.append(enc.encode(w.ground_truth("t")))
        return out, w.traffic.lane_changes

    a, na = run()
    b, nb = run()
    assert na >= 1 and na == nb
    assert a == b
