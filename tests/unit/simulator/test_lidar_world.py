"""The LiDAR in a real World and the generated roadside statics of a CARLA town."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from services.simulator.sensors.lidar import GROUND, STATIC, Lidar, LidarConfig
from services.simulator.world.buildings import BUILDING, BUILDING_MARGIN, POLE, generate, statics_for


def test_statics_are_deterministic_cached_and_clear_of_every_lane(town):
    rm = town("Town01")
    a, b = generate(rm), generate(rm)
    np.testing.assert_array_equal(a.x, b.x)
    assert statics_for(rm) is statics_for(rm)
    assert (a.kind == BUILDING).sum() > 50 and (a.kind == POLE).sum() > 50
    lanes = list(rm.lanes.values())
    tree = cKDTree(np.column_stack((np.concatenate([l.x for l in lanes]), np.concatenate([l.y for l in lanes]))))
    hw = 0.5 * np.concatenate([l.width for l in lanes])
    # Dense test points on every building footprint (finer than the generator's 5 x 5 grid).
    u = np.linspace(-0.5, 0.5, 11)
    gu, gv = (g.ravel() for g in np.meshgrid(u, u, indexing="ij"))
    k = a.kind == BUILDING
    c, s = np.cos(a.yaw[k])[:, None], np.sin(a.yaw[k])[:, None]
    px = a.x[k][:, None] + c * gu * a.length[k][:, None] - s * gv * a.width[k][:, None]
    py = a.y[k][:, None] + s * gu * a.length[k][:, None] + c * gv * a.width[k][:, None]
    d, i = tree.query(np.column_stack((px.ravel(), py.ravel())))
    # Between grid points the clearance may shrink a little, never onto a lane.
    assert (d - hw[i]).min() > BUILDING_MARGIN - 1.0


@pytest.mark.timeout(60)
def test_world_scan_sees_actors_and_leaves_the_world_unchanged(town):
    from services.simulator.world import World
    from services.simulator.world.scenario import SCENARIO_DIR, load_scenario

    town("Town01")
    sc = load_scenario(f"{SCENARIO_DIR}/junction_pedestrians.yaml")
    w1, w2 = World(sc), World(sc)
    lidar = Lidar(LidarConfig(), statics_for(w1.roadmap), seed=1)
    seen = set()
    for _ in range(20):
        w1.step()
        w2.step()
        scan = lidar.scan_world(w1)
        seen |= {scan.ids[j] for j in np.unique(scan.label[scan.label >= 0])}
    assert w1.ground_truth() == w2.ground_truth()  # the sensor draws from its own generator
    assert seen, "some actor is within range of the ego"
    assert (scan.label == GROUND).any() and (scan.label == STATIC).any()
    # Every actor return lies within its true box (in the sensor frame at the ego's pose).
    gt = w1.ground_truth()
    ex, ey, eyaw = gt.ego.x, gt.ego.y, gt.ego.yaw
    by_id = {a.id: a for a in gt.actors}
    p = scan.points
    c, s = np.cos(eyaw), np.sin(eyaw)
    mx, my = ex + c * p[:, 0] - s * p[:, 1], ey + s * p[:, 0] + c * p[:, 1]
    for j in np.unique(scan.label[scan.label >= 0]):
        a = by_id[scan.ids[j]]
        m = scan.label == j
        ca, sa = np.cos(a.yaw), np.sin(a.yaw)
        lx = ca * (mx[m] - a.x) + sa * (my[m] - a.y)
        ly = -sa * (mx[m] - a.x) + ca * (my[m] - a.y)
        assert np.abs(lx).max() <= a.length / 2 + 0.1 and np.abs(ly).max() <= a.width / 2 + 0.1
