"""Precision and recall per range bin (the benchmark's per-range table)."""

from __future__ import annotations

import pytest

from schemas.perception import DetectedObject
from services.perception.scoring import DetectionScore, Truth


def test_precision_recall_per_range_bin():
    def det(x, conf):
        return DetectedObject(kind="vehicle", confidence=conf, x=x, y=0.0, yaw=0.0, length=4.5, width=1.8, height=1.5)

    def truth(i, x):
        return Truth(f"g{i}", "vehicle", x, 0.0, 0.0, 4.5, 1.8, 50, abs(x))

    s = DetectionScore()
    # Near: one hit, one false alarm; 30-50 m: one positive missed; far: one hit.
    s.add([det(10.0, 0.9), det(20.0, 0.5), det(60.0, 0.6)], [truth(0, 10.0), truth(1, 40.0), truth(2, 60.0)])
    assert s.precision_recall("vehicle", 0.0, 30.0) == pytest.approx((0.5, 1.0))
    p, r = s.precision_recall("vehicle", 30.0, 50.0)
    assert p != p and r == 0.0  # no detections there: precision undefined (nan)
    assert s.precision_recall("vehicle", 50.0) == pytest.approx((1.0, 1.0))
    assert s.precision_recall("vehicle") == pytest.approx((2.0 / 3.0, 2.0 / 3.0))
