"""Oriented boxes in the ground plane: corners, BEV IoU, and non-maximum suppression.

The IoU of two oriented rectangles is the area of their intersection polygon (Sutherland-Hodgman
clipping of one rectangle by the other's four edges; the shoelace formula for its area) over the
union. Used by the detector (suppressing duplicate fragments of one object) and by the scoring.
"""

from __future__ import annotations

import math

import numpy as np


def corners(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    """(4, 2) corners of an oriented rectangle, counter-clockwise."""
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return local @ np.array([[c, s], [-s, c]]) + (x, y)


def _area(poly: np.ndarray) -> float:
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _clip(subject: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The part of convex polygon `subject` left of the directed edge a -> b."""
    if len(subject) == 0:
        return subject
    e = b - a
    side = e[0] * (subject[:, 1] - a[1]) - e[1] * (subject[:, 0] - a[0])
    out = []
    n = len(subject)
    for i in range(n):
        p, q = subject[i], subject[(i + 1) % n]
        sp, sq = side[i], side[(i + 1) % n]
        if sp >= 0:
            out.append(p)
        if (sp >= 0) != (sq >= 0):
            t = sp / (sp - sq)
            out.append(p + t * (q - p))
    return np.array(out) if out else np.zeros((0, 2))


def bev_iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """IoU of two oriented rectangles (x, y, yaw, length, width) in the ground plane."""
    if math.hypot(a[0] - b[0], a[1] - b[1]) > 0.5 * (math.hypot(a[3], a[4]) + math.hypot(b[3], b[4])):
        return 0.0
    pa, pb = corners(*a), corners(*b)
    inter = pa
    for i in range(4):
        inter = _clip(inter, pb[i], pb[(i + 1) % 4])
    ia = _area(inter)
    union = a[3] * a[4] + b[3] * b[4] - ia
    return ia / union if union > 0 else 0.0


def inside(px: float, py: float, box: tuple[float, ...]) -> bool:
    """True when the point (px, py) lies in the oriented rectangle (x, y, yaw, length, width)."""
    x, y, yaw, length, width = box[:5]
    c, s = math.cos(yaw), math.sin(yaw)
    u, v = c * (px - x) + s * (py - y), -s * (px - x) + c * (py - y)
    return abs(u) <= 0.5 * length and abs(v) <= 0.5 * width


def suppress(boxes: list[tuple[float, ...]], scores: list[float], iou: float = 0.05) -> list[int]:
    """Greedy NMS: indices kept, best score first; a box overlapping a kept one by more than `iou`, or
    whose centre lies inside it, is dropped."""
    keep: list[int] = []
    for i in sorted(range(len(boxes)), key=lambda k: -scores[k]):
        b = boxes[i]
        if any(bev_iou(b, boxes[j]) > iou or inside(b[0], b[1], boxes[j]) for j in keep):
            continue
        keep.append(i)
    return keep
