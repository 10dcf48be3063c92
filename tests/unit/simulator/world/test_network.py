"""The flat lane network (lookups, projection, conflicts, sidewalks, crossings) and box geometry."""

from __future__ import annotations

import math

import numpy as np

from paas.maps import LaneKey
from services.simulator.world.geometry import box_corners, overlapping_pairs
from services.simulator.world.network import LEFT, RIGHT, STOP_SIGN, STRAIGHT, network_for


def test_lookup_and_project_invert_each_other(town):
    net = network_for(town("Town01"))
    rng = np.random.default_rng(0)
    lanes = rng.integers(0, net.n, 200)
    s = rng.uniform(0.0, 1.0, 200) * net.length[lanes]
    x, y, _h, w = net.lookup(lanes, s)
    assert np.all(w > 0)
    for lane, si, xi, yi in zip(lanes[:50], s[:50], x[:50], y[:50], strict=True):
        sp, lat = net.project(int(lane), float(xi), float(yi))
        assert abs(sp - si) < 0.05 and abs(lat) < 0.02
        lane_obj = net.lanes[int(lane)]
        k = int(np.argmin(np.abs(lane_obj.distance - si)))
        assert math.hypot(lane_obj.x[k] - xi, lane_obj.y[k] - yi) < 0.5


def test_connectors_conflict_where_their_paths_meet(town):
    net = network_for(town("Town01"))
    assert np.array_equal(net.conflict, net.conflict.T)
    assert not net.conflict.diagonal().any()
    c = net.conn_of
    straight_east = c[net.index[LaneKey("41", 0, 1)]]  # 1 -> 0, eastbound
    left_from_south = c[net.index[LaneKey("33", 0, 1)]]  # 16 -> 1 westbound: crosses it
    straight_west = c[net.index[LaneKey("40", 0, -1)]]  # 0 -> 1, westbound: parallel, 4 m apart
    right_east = c[net.index[LaneKey("27", 0, 1)]]  # 1 -> 16: diverges from straight_east
    assert net.conflict[straight_east, left_from_south]
    assert not net.conflict[straight_east, straight_west]
    assert net.conflict[straight_east, right_east]
    # A vehicle on the right turn has cleared the straight path once past the diverge point.
    assert 0.0 < net.clear[straight_east, right_east] < net.length[net.index[LaneKey("27", 0, 1)]]
    turns = {net.turn[net.index[LaneKey(r, 0, l)]] for r, l in (("41", 1), ("27", 1), ("46", -1))}
    assert turns == {STRAIGHT, RIGHT, LEFT}


def test_adjacent_lanes_and_signs(town):
    net = network_for(town("Town04"))
    a = net.index[LaneKey("45", 0, -2)]
    assert net.adjacent(a, +1) == net.index[LaneKey("45", 0, -1)]
    assert net.adjacent(a, -1) == net.index[LaneKey("45", 0, -3)]
    assert net.adjacent(net.index[LaneKey("45", 0, -1)], +1) is None
    net7 = network_for(town("Town07"))
    assert net7.sign[net7.index[LaneKey("188", 0, 1)]] == STOP_SIGN


def test_sidewalks_link_up_and_crosswalks_become_crossings(town):
    net = network_for(town("Town10HD"))
    assert len(net.sidewalks) > 0 and len(net.sw_links) > 0
    assert len(net.crossings) >= 10
    for c in net.crossings:
        assert net.kind[c.lane_a] == 1 and net.kind[c.lane_b] == 1
        assert 5.0 < math.hypot(c.bx - c.ax, c.by - c.ay) < 30.0


def test_box_overlap_matches_the_geometry():
    # Two cars side by side 2 m apart (no overlap), a third rotated across the first (overlap).
    x = [0.0, 0.0, 2.0]
    y = [0.0, 2.0, -1.2]
    yaw = [0.0, 0.0, math.pi / 2]
    assert overlapping_pairs(x, y, yaw, [4.5] * 3, [1.8] * 3) == [(0, 2)]
    assert overlapping_pairs([0.0, 4.4], [0.0, 0.0], [0.0, 0.0], [4.5, 4.5], [1.8, 1.8]) == [(0, 1)]
    assert overlapping_pairs([0.0, 4.6], [0.0, 0.0], [0.0, 0.0], [4.5, 4.5], [1.8, 1.8]) == []
    corners = box_corners(0.0, 0.0, math.pi / 2, 4.0, 2.0)[0]
    assert np.allclose(sorted(corners[:, 1]), [-2, -2, 2, 2])
