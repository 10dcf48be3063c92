"""Traffic-light controllers: grouping, never greening conflicting approaches, timing, overrides, export."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.simulator.world.lights import GREEN, RED, YELLOW, LightController, LightOverride, LightTiming
from services.simulator.world.network import network_for

TOWNS = ["Town01", "Town02", "Town04", "Town06", "Town07", "Town10HD"]
PARALLEL = math.sin(math.radians(35.0))


@pytest.mark.parametrize("name", TOWNS)
def test_conflicting_approaches_are_never_green_together(town, name):
    net = network_for(town(name))
    lc = LightController(net, np.random.default_rng(7))
    assert len(lc.ids) > 0
    cycle = float(np.max(lc.group_count * (lc.green + lc.yellow + lc.all_red)))
    seen_green = np.zeros(len(lc.ids), dtype=bool)
    for t in np.arange(0.0, 2.0 * cycle, 0.05):
        state = lc.update(float(t))
        active = (state == GREEN) | (state == YELLOW)
        seen_green |= state == GREEN
        for j in range(len(lc.junctions)):
            on = np.nonzero(active & (lc.junction_index == j))[0]
            assert len(set(lc.group[on].tolist())) <= 1
            h = lc.heading[on]
            # Every pair of simultaneously active approaches is parallel or opposite.
            assert np.all(np.abs(np.sin(h[:, None] - h[None, :])) < PARALLEL)
    assert seen_green.all()  # and every light gets its green


def test_default_phases_match_carla(town):
    net = network_for(town("Town01"))
    lc = LightController(net, np.random.default_rng(0))
    li = 0
    states = [int(lc.update(float(t))[li]) for t in np.arange(0.0, 60.0, 0.05)]
    runs = []
    for s in states:
        if runs and runs[-1][0] == s:
            runs[-1][1] += 1
        else:
            runs.append([s, 1])
    inner = runs[1:-1]  # complete phases only
    durations = {GREEN: set(), YELLOW: set(), RED: set()}
    for s, n in inner:
        durations[s].add(round(n * 0.05, 1))
    assert durations[GREEN] == {10.0}
    assert durations[YELLOW] == {3.0}
    assert durations[RED] == {13.0}  # the other group's green + yellow


def test_override_sets_start_state_and_timing(town):
    net = network_for(town("Town01"))
    lc0 = LightController(net, np.random.default_rng(0))
    target = lc0.ids[3]
    ov = LightOverride(signal=target, start="red", elapsed=2.0, green=20.0, yellow=4.0, all_red=1.0)
    lc = LightController(net, np.random.default_rng(0), overrides=[ov])
    li = lc.ids.index(target)
    assert lc.state[li] == RED
    # Red lasts the other group's 20 + 4 + 1 s; 2 s of it are gone at t = 0.
    turned = next(t for t in np.arange(0.0, 40.0, 0.05) if lc.update(float(t))[li] == GREEN)
    assert abs(turned - 23.0) < 0.06
    by_point = LightController(
        net, np.random.default_rng(0), overrides=[LightOverride(at=(lc.stop_x[li][0], lc.stop_y[li][0]), start="green")]
    )
    assert by_point.state[li] == GREEN
    held = LightController(
        net, np.random.default_rng(0), overrides=[LightOverride(signal=target, start="yellow", hold=True)]
    )
    assert all(held.update(float(t))[li] == YELLOW for t in (0.0, 10.0, 100.0))


def test_random_offsets_differ_per_seed_and_timing_is_configurable(town):
    net = network_for(town("Town01"))
    a = LightController(net, np.random.default_rng(1))
    b = LightController(net, np.random.default_rng(2))
    assert not np.array_equal(a.offset, b.offset)
    slow = LightController(net, np.random.default_rng(1), timing=LightTiming(green=20.0, yellow=2.0))
    assert np.all(slow.green == 20.0) and np.all(slow.yellow == 2.0)


def test_exported_lights_carry_stop_lines_at_the_controlled_lanes(town):
    net = network_for(town("Town10HD"))
    lc = LightController(net, np.random.default_rng(0))
    msgs = lc.messages()
    assert [m.id for m in msgs] == lc.ids
    for m in msgs:
        assert m.state in ("green", "yellow", "red")
        assert len(m.stop_x) == len(m.stop_y) == len(m.lanes) > 0
        for x, y, name in zip(m.stop_x, m.stop_y, m.lanes, strict=True):
            road, section, lane = name.split(":")
            i = net.index[(road, int(section), int(lane))]
            assert net.in_junction[i]
            assert math.hypot(x - net.X[net.start[i]], y - net.Y[net.start[i]]) < 1e-9
