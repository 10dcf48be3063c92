"""Issue 7's remaining AP losses: which face of a far car is seen, the lowest ring's car bottoms, and
cyclists seen end-on (the detector's box heading, ground band and rider class)."""

from __future__ import annotations

import math

import numpy as np

from schemas.perception import Extrinsics
from services.perception.boxes import bev_iou
from services.perception.detector import CYCLIST_BACK, RIDER_GAP, DetectorConfig, classify, detect
from services.simulator.sensors.lidar import Boxes, Lidar, LidarConfig

MOUNT = Extrinsics(z=1.9)


def sweep(*rows, seed=0):
    a = np.array(rows, dtype=float).reshape(-1, 6)  # x, y, yaw, length, width, height
    boxes = Boxes(*(a[:, i] for i in range(6)), label=np.arange(len(a)), reflectivity=np.full(len(a), 0.6))
    return Lidar(LidarConfig(), seed=seed).scan((0.0, 0.0, 0.0), boxes).points


def near(dets, x, y, r):
    return [d for d in dets if math.hypot(d.x - x, d.y - y) < r]


def test_a_face_longer_than_a_car_is_wide_is_its_side():
    # A car 60 m out side-on, most of its side hidden by a post at 30 m: ~2 m of side left, one ring.
    car = (60.0, 0.0, 0.5 * math.pi, 4.5, 1.8, 1.5)
    post = (30.0, -0.6, 0.0, 0.3, 1.05, 2.5)
    dets = [d for d in near(detect(sweep(car, post), MOUNT), 60.0, 0.0, 4.0) if d.kind == "vehicle"]
    assert dets
    d = max(dets, key=lambda d: d.points)
    # The heading runs along the seen face (across the line of sight), not across it as for a back.
    assert abs(math.remainder(d.yaw - 0.5 * math.pi, math.pi)) < 0.2
    # Which end the post hides is unknown: grown about the seen piece's middle, the box still overlaps enough.
    assert bev_iou((d.x, d.y, d.yaw, d.length, d.width), car[:5]) > 0.5


def test_a_car_bottom_just_short_of_the_lowest_rings_ground_point_is_found():
    # The -1.6 deg ring reaches the ground 67.6 m out; a car's back at 66.3 m is hit ~2 cm up.
    car = (68.55, 0.0, 0.0, 4.5, 1.8, 1.5)
    dets = [d for d in near(detect(sweep(car), MOUNT), 68.55, 0.0, 3.0) if d.kind == "vehicle"]
    assert dets and bev_iou((dets[0].x, dets[0].y, dets[0].yaw, dets[0].length, dets[0].width), car[:5]) > 0.5
    # With the near band's 2 m margin and 5 cm floor out there too, those returns were ground.
    old = DetectorConfig(far_range=math.inf)
    assert not [d for d in near(detect(sweep(car), MOUNT, old), 68.55, 0.0, 3.0) if d.kind == "vehicle"]


def test_a_rider_seen_end_on_is_a_cyclist_and_a_person_beside_stays_a_pedestrian():
    bike = (15.0, -0.9, 0.0, 1.8, 0.6, 1.7)
    person = (15.0, 3.0, 0.0, 0.5, 0.5, 1.8)
    dets = detect(sweep(bike, person), MOUNT)
    [c] = near(dets, 15.0, -0.9, 1.5)
    [p] = near(dets, 15.0, 3.0, 1.0)
    assert c.kind == "cyclist" and p.kind == "pedestrian"
    # Box grown along the line of sight from the rider's back to the prior 1.8 x 0.6 m.
    assert abs(math.remainder(c.yaw, math.pi)) < 0.2 and c.length == 1.8
    assert bev_iou((c.x, c.y, c.yaw, c.length, c.width), bike[:5]) > 0.5


def test_end_on_rider_rule_needs_fine_columns_and_known_resolution():
    L, W, H, top = np.array([0.56]), np.array([0.05]), np.array([1.5]), np.array([1.83])
    assert classify(L, W, H, top, np.array([0.06]))[0] == "cyclist"  # 0.56 + one column >= CYCLIST_BACK
    assert classify(L, W, H, top, np.array([RIDER_GAP + 0.05]))[0] == "pedestrian"  # far: columns too coarse
    assert classify(L, W, H, top)[0] == "pedestrian"  # resolution unknown: no rider test
    assert classify(L - 0.1, W, H, top, np.array([0.06]))[0] == "pedestrian"  # narrower than a rider
    assert classify(L, W, np.array([1.75]), top, np.array([0.06]))[0] == "pedestrian"  # an adult's head
    assert CYCLIST_BACK < 0.6
