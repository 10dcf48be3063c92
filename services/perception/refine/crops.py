"""The refiner's inputs: each proposal's nearby obstacle points in the proposal's own frame, plus its context.

For proposal k (box centre (x, y), heading yaw, length L, width W, height H, class and confidence from the
classical detector) the crop holds the obstacle points (ground removed, z above the fitted ground plane) with
|u| <= L/2 + MARGIN and |v| <= W/2 + MARGIN, where (u, v) are their coordinates along and across the box.
Per point: u, v, z and the depth behind the box centre along the sensor ray (r_point - r_centre: what is
seen of an object is its near side). At most POINTS per crop, chosen evenly in scan order (deterministic);
fewer are zero-padded with a mask. Per proposal (GLOBAL features): range / 70 m, cos and sin of the
bearing from the sensor in the box frame (which faces are visible), L, W, H, log(1 + returns) / 5, the
classical class one-hot, the classical confidence. Everything is computed for all proposals x points at once.
"""

from __future__ import annotations

import math

import numpy as np

from schemas.perception import DetectedObject

CLASSES = ("vehicle", "pedestrian", "cyclist")
POINTS = 64
POINT_FEATURES = 4  # u, v, z, depth
GLOBAL_FEATURES = 11
MARGIN = 1.0  # m, around the proposal box


def proposal_array(dets: list[DetectedObject]) -> np.ndarray:
    """(K, 9) float64: x, y, yaw, length, width, height, class id, confidence, points."""
    return np.array(
        [(d.x, d.y, d.yaw, d.length, d.width, d.height, CLASSES.index(d.kind), d.confidence, d.points) for d in dets],
        dtype=np.float64,
    ).reshape(-1, 9)


def crops(obstacles: np.ndarray, props: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (K, POINTS, 4) float32, mask (K, POINTS) bool, global (K, GLOBAL_FEATURES) float32) of the
    (K, 9) proposals over the (M, 3) obstacle points (body frame, z above the ground)."""
    k = len(props)
    pts = np.zeros((k, POINTS, POINT_FEATURES), np.float32)
    mask = np.zeros((k, POINTS), bool)
    glob = np.zeros((k, GLOBAL_FEATURES), np.float32)
    if k == 0:
        return pts, mask, glob
    x, y, yaw, L, W = (props[:, i : i + 1] for i in range(5))
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = obstacles[None, :, 0] - x, obstacles[None, :, 1] - y  # (K, M)
    u, v = c * dx + s * dy, -s * dx + c * dy
    inside = (np.abs(u) <= 0.5 * L + MARGIN) & (np.abs(v) <= 0.5 * W + MARGIN)
    n = inside.sum(axis=1, keepdims=True)
    rank = np.cumsum(inside, axis=1) - 1
    # Evenly spread slots in scan order: point of rank r goes to slot r * POINTS // n (the first of each).
    slot = np.where(n > POINTS, rank * POINTS // np.maximum(n, 1), rank)
    prev = np.where(n > POINTS, (rank - 1) * POINTS // np.maximum(n, 1), rank - 1)
    take = inside & ((slot != prev) | (rank == 0)) & (slot < POINTS)
    kk, mm = np.nonzero(take)
    ss = slot[kk, mm]
    r_point = np.hypot(obstacles[mm, 0], obstacles[mm, 1])
    r_centre = np.hypot(props[kk, 0], props[kk, 1])
    pts[kk, ss, 0] = u[kk, mm]
    pts[kk, ss, 1] = v[kk, mm]
    pts[kk, ss, 2] = obstacles[mm, 2]
    pts[kk, ss, 3] = r_point - r_centre
    mask[kk, ss] = True
    rng = np.hypot(props[:, 0], props[:, 1])
    bearing = np.arctan2(props[:, 1], props[:, 0]) - props[:, 2]
    glob[:, 0] = rng / 70.0
    glob[:, 1] = np.cos(bearing)
    glob[:, 2] = np.sin(bearing)
    glob[:, 3:6] = props[:, 3:6]
    glob[:, 6] = np.log1p(props[:, 8]) / 5.0
    glob[np.arange(k), 7 + props[:, 6].astype(np.int64)] = 1.0
    glob[:, 10] = props[:, 7]
    return pts, mask, glob


def mirror(pts: np.ndarray, glob: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The crops of the mirror image y -> -y (training augmentation): v and the bearing's sine flip."""
    p, g = pts.copy(), glob.copy()
    p[..., 1] *= -1.0
    g[:, 2] *= -1.0
    return p, g


PRIOR = np.array([(4.5, 1.8), (0.5, 0.5), (1.8, 0.6)])
"""(length, width) anchors per class, m (as the classical detector's PRIOR): the sizes are regressed from them."""
DELTAS = 5  # du, dv, log L / L0, log W / W0, heading residual


def box_frame_delta(props: np.ndarray, boxes: np.ndarray, cls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Regression targets of (K, >=5) boxes (x, y, yaw, length, width) of classes `cls` (K,) relative to the
    proposals: deltas (K, 5) du, dv (m, proposal frame), log L / L0, log W / W0 (L0, W0: the class's PRIOR)
    and the heading residual (rad), with the heading bin (K,) int: the heading change modulo pi, taken in
    [-pi/4, 3pi/4), is bin x pi/2 + residual, residual in [-pi/4, pi/4) (bin 1: the proposal had the
    object's side for its back, the usual mistake on a far car, told apart by a class, not averaged away)."""
    c, s = np.cos(props[:, 2]), np.sin(props[:, 2])
    dx, dy = boxes[:, 0] - props[:, 0], boxes[:, 1] - props[:, 1]
    dyaw = (boxes[:, 2] - props[:, 2] + 0.25 * math.pi) % math.pi - 0.25 * math.pi
    heading_bin = (dyaw >= 0.25 * math.pi).astype(np.int64)
    prior = PRIOR[cls]
    deltas = np.column_stack(
        (
            c * dx + s * dy,
            -s * dx + c * dy,
            np.log(boxes[:, 3] / prior[:, 0]),
            np.log(boxes[:, 4] / prior[:, 1]),
            dyaw - 0.5 * math.pi * heading_bin,
        )
    )
    return deltas, heading_bin


def apply_delta(props: np.ndarray, delta: np.ndarray, heading_bin: np.ndarray, cls: np.ndarray) -> np.ndarray:
    """(K, 5) boxes x, y, yaw, length, width from the proposals, (K, 5) deltas, heading bins and classes
    (inverse of box_frame_delta)."""
    c, s = np.cos(props[:, 2]), np.sin(props[:, 2])
    du, dv = delta[:, 0], delta[:, 1]
    yaw = props[:, 2] + 0.5 * math.pi * heading_bin + delta[:, 4]
    yaw = (yaw + 0.5 * math.pi) % math.pi - 0.5 * math.pi
    prior = PRIOR[cls]
    return np.column_stack(
        (
            props[:, 0] + c * du - s * dv,
            props[:, 1] + s * du + c * dv,
            yaw,
            prior[:, 0] * np.exp(np.clip(delta[:, 2], -2, 2)),
            prior[:, 1] * np.exp(np.clip(delta[:, 3], -2, 2)),
        )
    )
