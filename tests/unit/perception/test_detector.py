"""The classical detector on synthetic sweeps of the simulator's LiDAR model: boxes, classes, rejections."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.perception import Extrinsics
from services.perception.boxes import bev_iou
from services.perception.detector import DetectorConfig, classify, cluster, detect, fit_ground, lshape
from services.simulator.sensors.lidar import Boxes, Lidar, LidarConfig
from services.simulator.world.buildings import BUILDING, POLE, StaticBoxes

MOUNT = Extrinsics(z=1.9)


def sweep(*rows, statics=None, noise=True, seed=0):
    """Points of a sweep at the origin among rows (x, y, yaw, length, width, height)."""
    cfg = LidarConfig() if noise else LidarConfig(range_noise=0.0, dropout=0.0)
    lidar = Lidar(cfg, statics=statics, seed=seed)
    a = np.array(rows, dtype=float).reshape(-1, 6)
    boxes = Boxes(*(a[:, i] for i in range(6)), label=np.arange(len(a)), reflectivity=np.full(len(a), 0.6))
    return lidar.scan((0.0, 0.0, 0.0), boxes).points


def near(dets, x, y, r=1.5):
    return [d for d in dets if math.hypot(d.x - x, d.y - y) < r]


def yaw_err(a, b):
    """Heading difference modulo pi (the detector's yaw is ambiguous by pi)."""
    return abs((a - b + math.pi / 2) % math.pi - math.pi / 2)


def test_ground_plane_fit_recovers_a_tilted_plane():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-30, 30, 5000), rng.uniform(-30, 30, 5000)
    z = 0.01 * x - 0.02 * y + 0.05 + rng.normal(0, 0.01, 5000)
    obstacle = np.column_stack((rng.uniform(5, 6, 200), rng.uniform(5, 6, 200), rng.uniform(0.5, 1.5, 200)))
    xyz = np.vstack((np.column_stack((x, y, z)), obstacle))
    ground, (a, b, c) = fit_ground(xyz, DetectorConfig())
    assert (
        a == pytest.approx(0.01, abs=1e-3)
        and b == pytest.approx(-0.02, abs=1e-3)
        and c == pytest.approx(0.05, abs=0.01)
    )
    assert ground[:5000].mean() > 0.99 and not ground[5000:].any()


@pytest.mark.parametrize("yaw", [0.0, 0.35, 1.2, -0.8])
def test_a_car_seen_at_an_angle_gives_its_box(yaw):
    truth = (12.0, 4.0, yaw, 4.5, 1.8)
    dets = detect(sweep((12.0, 4.0, yaw, 4.5, 1.8, 1.5)), MOUNT)
    [d] = near(dets, 12.0, 4.0)
    assert d.kind == "vehicle" and d.points > 50
    assert yaw_err(d.yaw, yaw) < 0.1
    assert bev_iou((d.x, d.y, d.yaw, d.length, d.width), truth) > 0.7
    assert 1.2 <= d.height <= 1.6 and 0.5 < d.confidence <= 1.0


def test_a_car_seen_only_from_behind_is_completed_away_from_the_sensor():
    # 25 m straight ahead with the ego's heading: only its back (1.8 m) and roof edge are visible.
    dets = detect(sweep((25.0, 0.0, 0.0, 4.5, 1.8, 1.5)), MOUNT)
    [d] = near(dets, 25.0, 0.0, r=2.5)
    assert d.kind == "vehicle" and yaw_err(d.yaw, 0.0) < 0.1
    assert abs(d.x - 25.0) < 0.4 and abs(d.y) < 0.3  # not centred on the back face at x = 22.75


def test_pedestrians_near_and_far_and_side_by_side():
    dets = detect(
        sweep((8.0, -3.0, 0.0, 0.5, 0.5, 1.8), (8.0, 0.0, 0.0, 0.5, 0.5, 1.8), (35.0, 10.0, 1.0, 0.5, 0.5, 1.8)), MOUNT
    )
    for x, y in ((8.0, -3.0), (8.0, 0.0), (35.0, 10.0)):
        [d] = near(dets, x, y, r=1.0)
        assert d.kind == "pedestrian"
        assert math.hypot(d.x - x, d.y - y) < 0.3
        assert d.length <= 1.0 and d.width <= 1.0


def test_a_pedestrian_beside_a_car_is_kept_apart():
    dets = detect(sweep((15.0, 0.0, 0.0, 4.5, 1.8, 1.5), (15.0, 2.2, 0.0, 0.5, 0.5, 1.8)), MOUNT)
    kinds = sorted(d.kind for d in near(dets, 15.0, 1.0, r=3.5))
    assert kinds == ["pedestrian", "vehicle"]


def test_buildings_poles_and_bare_ground_give_no_detection():
    st = StaticBoxes(
        x=np.array([0.0, 10.0]),
        y=np.array([14.0, -6.0]),
        yaw=np.zeros(2),
        length=np.array([18.0, 0.25]),
        width=np.array([8.0, 0.25]),
        height=np.array([9.0, 4.0]),
        kind=np.array([BUILDING, POLE], dtype=np.int8),
    )
    assert detect(sweep(statics=st), MOUNT) == []
    assert detect(np.zeros((0, 4), dtype=np.float32), MOUNT) == []
    cl = cluster(sweep(), MOUNT)
    assert cl.ground_points > 30000 and (cl.cluster < 0).all()


def test_mount_offset_is_applied():
    pts = sweep((10.0, 0.0, 0.0, 4.5, 1.8, 1.5))
    moved = detect(pts, Extrinsics(x=1.5, z=1.9))
    [d] = near(moved, 11.5, 0.0, r=2.5)
    assert abs(d.x - 11.5) < 0.3


def test_lshape_recovers_the_heading_of_two_visible_sides():
    theta = math.radians(20.0)
    s = np.linspace(0.0, 4.0, 40)
    t = np.linspace(0.0, 1.8, 20)
    local = np.vstack((np.column_stack((s, np.zeros_like(s))), np.column_stack((np.zeros_like(t), t))))
    c, sn = math.cos(theta), math.sin(theta)
    x, y = 10 + c * local[:, 0] - sn * local[:, 1], 5 + sn * local[:, 0] + c * local[:, 1]
    cx, cy, th, e1, e2 = lshape(x, y, np.zeros(len(x), dtype=np.int64), 1, DetectorConfig(angle_step_deg=1.0))
    assert yaw_err(float(th[0]), theta) < math.radians(1.5)
    assert sorted([float(e1[0]), float(e2[0])]) == pytest.approx([1.8, 4.0], abs=0.1)
    mid = (10 + c * 2.0 - sn * 0.9, 5 + sn * 2.0 + c * 0.9)
    assert math.hypot(float(cx[0]) - mid[0], float(cy[0]) - mid[1]) < 0.1


def test_classes_by_size_and_reachable_height():
    L = np.array([4.5, 0.5, 1.8, 0.3, 1.8, 20.0])
    W = np.array([1.8, 0.5, 0.6, 0.3, 0.05, 1.0])
    H = np.array([1.5, 1.8, 1.7, 0.3, 0.5, 1.0])
    top = np.array([1.5, 1.8, 1.7, 0.3, 1.7, 1.0])
    assert list(classify(L, W, H, top)) == ["vehicle", "pedestrian", "cyclist", "", "vehicle", "vehicle"]
    # Without the reachable-height bound, a far car's single low ring is not an object.
    assert classify(np.array([1.8]), np.array([0.05]), np.array([0.5]))[0] == ""
