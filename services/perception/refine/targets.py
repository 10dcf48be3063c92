"""Training targets of the refiner: each proposal matched to the ground-truth box it stands for.

A proposal is matched to the ground-truth object (any class) of highest BEV IoU when that IoU is at least
MATCH_IOU, else to the object whose box (grown by MATCH_GROW per side) holds the proposal's centre (a far
car's corner grown to the wrong side still marks a car there). Its label is that object's class, or
background when nothing matches; proposals on objects with fewer than MIN_RETURNS returns are ignored
(the scoring's "don't care"). The box targets are the matched box relative to the proposal
(:func:`.crops.box_frame_delta` for the object's class), used for the matched proposals only.
"""

from __future__ import annotations

import numpy as np

from services.perception.boxes import bev_iou, inside
from services.perception.refine.crops import DELTAS, box_frame_delta

MATCH_IOU = 0.2
MATCH_GROW = 0.3  # m
MIN_RETURNS = 3


def match(props: np.ndarray, boxes: np.ndarray, classes: np.ndarray, returns: np.ndarray):
    """(labels (K,) int64: 0 background, 1 + class; weights (K,) float32: 0 = ignored; deltas (K, 5) float32;
    heading bins (K,) int64; matched boxes (K, 5) float64 x, y, yaw, length, width, zero when unmatched)
    of the (K, 9) proposals against one frame's (M, 7) ground-truth boxes x, y, z, l, w, h, yaw."""
    k = len(props)
    labels = np.zeros(k, np.int64)
    weight = np.ones(k, np.float32)
    deltas = np.zeros((k, DELTAS), np.float32)
    heading_bin = np.zeros(k, np.int64)
    target = np.zeros((k, 5))
    if k == 0 or len(boxes) == 0:
        return labels, weight, deltas, heading_bin, target
    gt = [(float(b[0]), float(b[1]), float(b[6]), float(b[3]), float(b[4])) for b in boxes]
    matched = np.full(k, -1)
    for i, p in enumerate(props):
        box = (p[0], p[1], p[2], p[3], p[4])
        ious = np.array([bev_iou(box, g) for g in gt])
        j = int(np.argmax(ious))
        if ious[j] >= MATCH_IOU:
            matched[i] = j
            continue
        for j, g in enumerate(gt):
            if inside(p[0], p[1], (g[0], g[1], g[2], g[3] + 2 * MATCH_GROW, g[4] + 2 * MATCH_GROW)):
                matched[i] = j
                break
    hit = matched >= 0
    labels[hit] = 1 + classes[matched[hit]].astype(np.int64)
    weight[hit & (returns[np.maximum(matched, 0)] < MIN_RETURNS)] = 0.0
    if hit.any():
        g = boxes[matched[hit]]
        target[hit] = np.column_stack((g[:, 0], g[:, 1], g[:, 6], g[:, 3], g[:, 4]))
        deltas[hit], heading_bin[hit] = box_frame_delta(props[hit], target[hit], labels[hit] - 1)
    return labels, weight, deltas, heading_bin, target
