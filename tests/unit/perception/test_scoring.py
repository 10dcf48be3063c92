"""Box geometry and the benchmark's metrics against hand-computed values."""

from __future__ import annotations

import math

import pytest

from schemas.perception import DetectedObject, TrackedObject
from services.perception.boxes import bev_iou, inside, suppress
from services.perception.scoring import DetectionScore, TrackingScore, Truth


def test_bev_iou_of_known_overlaps():
    a = (0.0, 0.0, 0.0, 4.0, 2.0)
    assert bev_iou(a, a) == pytest.approx(1.0)
    assert bev_iou(a, (2.0, 0.0, 0.0, 4.0, 2.0)) == pytest.approx(1.0 / 3.0)  # half overlap: 4 / 12
    assert bev_iou(a, (0.0, 0.0, math.pi, 4.0, 2.0)) == pytest.approx(1.0)
    assert bev_iou((0, 0, 0, 4.0, 1.0), (0, 0, math.pi / 2, 4.0, 1.0)) == pytest.approx(1.0 / 7.0)  # a cross
    # A unit square and the same square turned 45 deg: the octagon has area 2 (sqrt 2 - 1).
    oct_area = 2.0 * (math.sqrt(2.0) - 1.0)
    assert bev_iou((0, 0, 0, 1, 1), (0, 0, math.pi / 4, 1, 1)) == pytest.approx(oct_area / (2 - oct_area))
    assert bev_iou(a, (10.0, 0.0, 0.0, 4.0, 2.0)) == 0.0


def test_inside_and_suppression():
    assert inside(1.9, 0.9, (0, 0, 0, 4, 2)) and not inside(2.1, 0.0, (0, 0, 0, 4, 2))
    boxes = [(0, 0, 0, 4, 2), (0.5, 0, 0, 4, 2), (10, 0, 0, 4, 2), (1.5, 0.5, 1.0, 0.5, 0.5)]
    assert suppress(boxes, [5.0, 10.0, 1.0, 3.0]) == [1, 2]


def _det(x, conf, kind="vehicle"):
    return DetectedObject(kind=kind, confidence=conf, x=x, y=0.0, yaw=0.0, length=4.5, width=1.8, height=1.5)


def _truth(i, x, points=50, kind="vehicle"):
    return Truth(f"g{i}", kind, x, 0.0, 0.0, 4.5, 1.8, points, abs(x))


def test_average_precision_and_dont_care():
    s = DetectionScore()
    # Two positives; detections: a hit (0.9), a false alarm (0.8), a hit (0.7), one on a don't-care (0.95).
    s.add(
        [_det(10.0, 0.9), _det(40.0, 0.8), _det(20.3, 0.7), _det(60.0, 0.95)],
        [_truth(0, 10.0), _truth(1, 20.0), _truth(2, 60.0, points=1)],
    )
    # PR points: (0.5, 1.0), (0.5, 0.5), (1.0, 2/3) -> AP = 0.5 * 1 + 0.5 * 2/3.
    assert s.ap("vehicle") == pytest.approx(0.5 + 0.5 * 2.0 / 3.0)
    assert s.precision_recall("vehicle") == pytest.approx((2.0 / 3.0, 1.0))
    assert s.ap("vehicle", 0.0, 15.0) == pytest.approx(1.0)
    assert math.isnan(s.ap("pedestrian"))


def _trk(tid, x, v=0.0):
    return TrackedObject(id=tid, kind="vehicle", x=x, y=0.0, yaw=0.0, v=v, length=4.5, width=1.8, height=1.5)


def test_mota_counts_misses_false_tracks_and_id_switches():
    s = TrackingScore()
    g = [_truth(0, 10.0), _truth(1, 30.0)]
    s.add([_trk("a", 10.2), _trk("b", 30.0)], g)  # both matched
    s.add([_trk("c", 10.1), _trk("x", 50.0)], g)  # g0 switches a -> c, g1 missed, x false
    assert (s.gt, s.fn, s.fp, s.idsw) == (4, 1, 1, 1)
    assert s.mota == pytest.approx(1.0 - 3.0 / 4.0)
    assert max(s.pos_err) == pytest.approx(0.2)
