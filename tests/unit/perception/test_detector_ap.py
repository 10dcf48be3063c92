"""The classical detector's accuracy fixes (issue 7's AP targets): grazing-ray ground band, the
pedestrian height bound, crowds split, confidence from the seen share of the box, range cut."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.perception import Extrinsics
from services.perception.boxes import bev_iou
from services.perception.detector import (
    PED_MIN_TOP,
    PRIOR,
    VISIBLE_FLOOR,
    DetectorConfig,
    classify,
    confidence,
    detect,
    ground_threshold,
)
from services.simulator.sensors.lidar import Boxes, Lidar, LidarConfig
from services.simulator.world.buildings import BUILDING, StaticBoxes

MOUNT = Extrinsics(z=1.9)


def sweep(*rows, seed=0):
    a = np.array(rows, dtype=float).reshape(-1, 6)
    boxes = Boxes(*(a[:, i] for i in range(6)), label=np.arange(len(a)), reflectivity=np.full(len(a), 0.6))
    return Lidar(LidarConfig(), seed=seed).scan((0.0, 0.0, 0.0), boxes).points


def near(dets, x, y, r):
    return [d for d in dets if math.hypot(d.x - x, d.y - y) < r]


def test_ground_band_shrinks_with_the_rays_slope():
    cfg = DetectorConfig()
    # Steep ray (10 m, 1.9 m sensor): the full band; a -2.7 deg ray at 40 m: slope 0.047 -> 0.095 m;
    # at 64 m (beyond far_range): slope 0.028 -> 0.017 m.
    pts = np.array(
        [
            [10.0, 0.0, 0.0],
            [40.0, 0.0, 1.9 - 40.0 * math.tan(math.radians(2.7))],
            [64.0, 0.0, 1.9 - 64.0 * math.tan(math.radians(1.61))],
            [200.0, 0.0, 0.0],
        ]
    )
    thr = ground_threshold(pts, 1.9, cfg)
    assert thr[0] == pytest.approx(cfg.ground_height)
    assert thr[1] == pytest.approx(math.tan(math.radians(2.7)) * cfg.ground_range_margin, rel=0.02)
    assert thr[2] == pytest.approx(math.tan(math.radians(1.61)) * cfg.far_range_margin, rel=0.02)
    assert thr[3] == pytest.approx(cfg.far_min_ground_height)
    # Without the sensor height (or with the margin off) the band is the fixed one.
    assert (ground_threshold(pts, 0.0, cfg) == cfg.ground_height).all()


def test_a_far_car_under_the_lowest_ground_ring_is_found():
    # At 64 m only the -1.6 deg ring hits a 1.5 m car, ~0.11 m above the ground: ground by the fixed band.
    car = (65.0, 5.0, 0.4, 4.5, 1.8, 1.5)
    [d] = near(detect(sweep(car), MOUNT), 65.0, 5.0, 3.0)
    assert d.kind == "vehicle" and d.points >= 6
    fixed = near(detect(sweep(car), MOUNT, DetectorConfig(ground_range_margin=0.0)), 65.0, 5.0, 3.0)
    assert sum(f.points for f in fixed) < d.points / 2  # most of its returns were taken for ground


def test_a_low_piece_the_next_ring_passed_over_is_a_vehicle_not_a_pedestrian():
    L, W = np.array([0.7, 0.5, 0.7]), np.array([0.1, 0.5, 0.1])
    H = np.array([0.3, 1.6, 1.2])
    top = np.array([1.56, 2.8, 1.75])  # the ring above passes at 1.56 m: lower than a person
    assert list(classify(L, W, H, top)) == ["vehicle", "pedestrian", "pedestrian"]
    assert (
        classify(np.array([0.7]), np.array([0.1]), np.array([0.3]), np.array([PED_MIN_TOP + 0.01]))[0] == "pedestrian"
    )


def test_a_far_partly_hidden_car_end_on_is_a_vehicle_box():
    # A car 52 m ahead, its back half hidden by a nearer car offset to the side.
    dets = detect(sweep((52.0, 0.0, 0.0, 4.5, 1.8, 1.5), (26.0, -1.2, 0.0, 4.5, 1.8, 1.5)), MOUNT)
    far = near(dets, 52.0, 0.0, 3.0)
    assert far and all(d.kind == "vehicle" for d in far)
    assert max(bev_iou((d.x, d.y, d.yaw, d.length, d.width), (52.0, 0.0, 0.0, 4.5, 1.8)) for d in far) > 0.3


@pytest.mark.parametrize("yaw", [0.5, -0.6])
def test_a_partial_l_shape_gives_the_heading_and_a_grown_box(yaw):
    # 30 m out at an angle: the near corner's two faces are seen, sparse rows; the box is grown to the prior.
    truth = (30.0, -6.0, yaw, 4.5, 1.8)
    [d] = near(detect(sweep((*truth, 1.5)), MOUNT), 30.0, -6.0, 2.5)
    assert d.kind == "vehicle"
    assert abs((d.yaw - yaw + math.pi / 2) % math.pi - math.pi / 2) < 0.1
    assert bev_iou((d.x, d.y, d.yaw, d.length, d.width), truth) >= 0.7


def test_a_car_seen_only_from_behind_is_grown_to_iou_07():
    truth = (20.0, 3.5, 0.0, 4.5, 1.8)
    [d] = [d for d in near(detect(sweep((*truth, 1.5)), MOUNT), 20.0, 3.5, 2.5) if d.kind == "vehicle"]
    assert bev_iou((d.x, d.y, d.yaw, d.length, d.width), truth) >= 0.7


@pytest.mark.parametrize("x0", [10.0, 18.0])
def test_a_group_of_pedestrians_is_not_a_car(x0):
    # Four people 0.2-0.3 m apart: one BEV cluster. (At 15 m no ring passes above 1.6 m on them: not split.)
    rows = [(x0 + dx, 2.0 + dy, 0.0, 0.5, 0.5, 1.8) for dx, dy in ((0, 0), (0, 0.7), (0.7, 0.3), (0.7, 1.0))]
    dets = near(detect(sweep(*rows), MOUNT), x0 + 0.35, 2.5, 2.5)
    assert [d.kind for d in dets].count("vehicle") == 0
    assert len([d for d in dets if d.kind == "pedestrian"]) >= 3


def test_confidence_ranks_well_seen_boxes_first():
    L0, W0 = PRIOR["vehicle"]
    full = confidence("vehicle", 30, L0, W0)
    piece = confidence("vehicle", 30, 0.9, 0.1)
    assert full == pytest.approx(1.0 - math.exp(-30 / 12.0))
    seen = (0.9 + 0.1) / (L0 + W0)
    assert piece == pytest.approx(full * (VISIBLE_FLOOR + (1 - VISIBLE_FLOOR) * seen))
    assert piece < full and confidence("pedestrian", 5, 0.5, 0.5) == pytest.approx(1.0 - math.exp(-5 / 4.0))


def test_boxes_grown_past_the_range_are_dropped():
    # A car's back face (one ring, 0.6 m up) 66 m and 69.6 m ahead: grown by the prior, the second
    # box's centre lies at 71.85 m, beyond the 70 m the detector reports (and the benchmark scores).
    def back(x0):
        y = np.linspace(-0.85, 0.85, 12)
        return np.column_stack((np.full(12, x0), y, np.full(12, 0.6 - 1.9), np.full(12, 0.5))).astype(np.float32)

    [d] = detect(back(66.0), MOUNT)
    assert d.kind == "vehicle" and math.hypot(d.x, d.y) == pytest.approx(66.0 + 2.25, abs=0.05)
    assert detect(back(69.6), MOUNT) == []


def test_a_low_building_corner_far_away_is_not_a_vehicle():
    # 4 m tall, 62 m out: the rings that reach it stop below 3 m, so it is not "tall"; its two walls give a
    # 8 x 6 m rectangle, wider than any road vehicle.
    st = StaticBoxes(
        x=np.array([62.0]),
        y=np.array([-6.0]),
        yaw=np.array([0.5]),
        length=np.array([8.0]),
        width=np.array([6.0]),
        height=np.array([4.0]),
        kind=np.array([BUILDING], dtype=np.int8),
    )
    pts = Lidar(LidarConfig(), statics=st, seed=0).scan((0.0, 0.0, 0.0), sweep_boxes()).points
    assert detect(pts, MOUNT) == []
    assert [d.kind for d in detect(pts, MOUNT, DetectorConfig(max_vehicle_width=100.0))] == ["vehicle"]


def sweep_boxes():
    z = np.zeros(0)
    return Boxes(z, z, z, z, z, z, label=np.zeros(0, dtype=np.int64), reflectivity=z)
