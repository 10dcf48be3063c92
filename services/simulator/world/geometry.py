"""Small vectorised planar helpers: angle wrapping, oriented boxes and their overlap (SAT)."""

from __future__ import annotations

import numpy as np


def wrap(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi) (cheap form for the hot path; use paas.maps for (-pi, pi])."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def box_corners(x, y, yaw, length, width) -> np.ndarray:
    """Corners (N, 4, 2) of oriented boxes given by centre, yaw and size (arrays of length N)."""
    x, y, yaw, length, width = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, yaw, length, width))
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    u = np.array([1.0, 1.0, -1.0, -1.0])
    v = np.array([1.0, -1.0, -1.0, 1.0])
    du = hl[:, None] * u[None, :]
    dv = hw[:, None] * v[None, :]
    cx = x[:, None] + c[:, None] * du - s[:, None] * dv
    cy = y[:, None] + s[:, None] * du + c[:, None] * dv
    return np.stack((cx, cy), axis=-1)


def overlapping_pairs(x, y, yaw, length, width, *, margin: float = 0.0) -> list[tuple[int, int]]:
    """Index pairs (i < j) of oriented boxes that overlap (separating-axis test on both boxes' axes).

    ``margin`` shrinks every box by that much on each side (a tolerance for touching boxes).
    """
    x, y, yaw, length, width = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, yaw, length, width))
    n = len(x)
    if n < 2:
        return []
    length = np.maximum(length - 2 * margin, 0.0)
    width = np.maximum(width - 2 * margin, 0.0)
    corners = box_corners(x, y, yaw, length, width)
    i, j = np.triu_indices(n, 1)
    radius = 0.5 * np.hypot(length, width)
    near = np.hypot(x[i] - x[j], y[i] - y[j]) <= radius[i] + radius[j]
    i, j = i[near], j[near]
    if len(i) == 0:
        return []
    separated = np.zeros(len(i), dtype=bool)
    for owner in (i, j):
        for axis_yaw in (yaw[owner], yaw[owner] + 0.5 * np.pi):
            ax = np.stack((np.cos(axis_yaw), np.sin(axis_yaw)), axis=-1)[:, None, :]
            pa = np.sum(corners[i] * ax, axis=-1)
            pb = np.sum(corners[j] * ax, axis=-1)
            separated |= (pa.max(axis=1) < pb.min(axis=1)) | (pb.max(axis=1) < pa.min(axis=1))
    return [(int(a), int(b)) for a, b in zip(i[~separated], j[~separated], strict=True)]
