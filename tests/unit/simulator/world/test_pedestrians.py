"""Pedestrians: stay on sidewalks unless crossing, cross at crosswalks, blind-spot pedestrian triggers."""

from __future__ import annotations

import math

import numpy as np

from services.simulator.world.geometry import box_corners
from services.simulator.world.pedestrians import CROSS, WAIT, WALK
from services.simulator.world.scenario import load_scenario
from services.simulator.world.world import World

SIDEWALK = frozenset({"sidewalk"})


def _segments_intersect(p, q, a, b) -> bool:
    def orient(u, v, w):
        return (v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0])

    return orient(p, q, a) * orient(p, q, b) < 0 and orient(a, b, p) * orient(a, b, q) < 0


def _distance_to_polygon(x: float, y: float, poly: np.ndarray) -> float:
    a, b = poly[:-1], poly[1:]
    d = b - a
    f = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / np.maximum((d**2).sum(axis=1), 1e-12), 0, 1)
    return float(np.min(np.hypot(a[:, 0] + f * d[:, 0] - x, a[:, 1] + f * d[:, 1] - y)))


def test_walkers_stay_on_sidewalks_and_cross_only_near_crosswalks(town, make_scenario):
    rm = town("Town10HD")
    sc = make_scenario(
        "Town10HD", (11.32, -13.22, 3.1388), (-41.8, 10.0), pedestrians=50, around=(-48.5, -19.5), radius=70.0
    )
    world = World.from_scenario(sc, seed=4)
    peds = world.peds
    peds.cross_prob[:] = 0.8
    crossings = 0
    before = peds.mode.copy()
    for k in range(int(40.0 / 0.05)):
        world.step()
        crossings += int(np.sum((before != CROSS) & (peds.mode == CROSS)))
        before = peds.mode.copy()
        if k % 5:
            continue
        for i in np.nonzero(peds.mode == WALK)[0]:
            m = rm.lanes_near(float(peds.x[i]), float(peds.y[i]), types=SIDEWALK, k=16)[0]
            half = 0.5 * float(rm.lanes[m.key].width[m.index])
            assert m.offset <= half + 0.05, f"{peds.ids[i]} {m.offset:.2f} m off its sidewalk (half width {half})"
        for i in np.nonzero(peds.mode == CROSS)[0]:
            d = min(_distance_to_polygon(float(peds.x[i]), float(peds.y[i]), c.polygon) for c in rm.crosswalks)
            assert d < 6.5, f"{peds.ids[i]} crossing {d:.1f} m away from any crosswalk"
    assert crossings >= 5


def test_blind_spot_pedestrian_waits_hidden_then_crosses(town, follow):
    town("Town10HD")
    sc = load_scenario("pedestrian_behind_parked_car")
    world = World.from_scenario(sc)
    child = world.peds.index_of("child")
    van = world.traffic.index_of("van")
    trigger = next(p.trigger for p in sc.pedestrians if p.id == "child")
    start = (float(world.peds.x[child]), float(world.peds.y[child]))
    tr = world.traffic
    corners = box_corners(tr.x[van], tr.y[van], tr.yaw[van], tr.length[van], tr.width[van])[0]
    fired_at = None
    for _ in range(int(20.0 / 0.05)):
        ex, ey = world.ego.centre
        dist = math.hypot(ex - world.peds.x[child], ey - world.peds.y[child])
        mode_before = world.peds.mode[child]
        world.step(command=follow(world, 8.0))
        if mode_before == WAIT:
            if dist > trigger.ego_within:
                assert world.peds.mode[child] == WAIT
                assert (world.peds.x[child], world.peds.y[child]) == start
            else:
                fired_at = (ex, ey)
                break
    assert fired_at is not None, "the ego never came within the trigger distance"
    assert world.peds.mode[child] == CROSS
    # Hidden: the line of sight from the ego's front to the child crosses the van's body.
    yaw = world.ego.state.yaw
    eye = (fired_at[0] + 2.0 * math.cos(yaw), fired_at[1] + 2.0 * math.sin(yaw))
    edges = [(corners[k], corners[(k + 1) % 4]) for k in range(4)]
    assert any(_segments_intersect(eye, start, a, b) for a, b in edges)
    # It then steps out across the road, towards the ego's lane (left of the van's heading).
    for _ in range(20):
        world.step(command=follow(world, 8.0))
    dx, dy = world.peds.x[child] - start[0], world.peds.y[child] - start[1]
    lateral = -math.sin(tr.yaw[van]) * dx + math.cos(tr.yaw[van]) * dy
    assert lateral > 1.5


def test_scripted_crossing_starts_on_its_trigger_and_ends_on_the_far_sidewalk(town):
    town("Town02")
    world = World.from_scenario(load_scenario("jaywalker"))
    i = world.peds.index_of("jaywalker")
    start = (world.peds.x[i], world.peds.y[i])
    end = world.peds.path[i][-1]
    assert math.hypot(end[0] - start[0], end[1] - start[1]) > 8.0  # across both lanes
    for _ in range(40):
        world.step()  # the ego stands 70 m away: no trigger
    assert world.peds.mode[i] == WAIT
    world.peds.trigger(i)
    for _ in range(int(30.0 / 0.05)):
        world.step()
    assert world.peds.mode[i] == WALK
    hit = world.net.nearest_sidewalk(float(world.peds.x[i]), float(world.peds.y[i]), max_distance=3.5)
    assert hit is not None
