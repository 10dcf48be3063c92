"""Pillar voxelisation (PointPillars, Lang et al. 2019, sec. 2.1), vectorised over all points at once.

Body-frame points (x, y, z above the ground, intensity) inside the BEV grid are binned into vertical
columns ("pillars") of `pillar` x `pillar` m. Each point gets the 9 PointPillars features
(x, y, z, intensity, x - x_c, y - y_c, z - z_c with (x_c, y_c, z_c) the mean of its pillar's points,
x - x_p, y - y_p with (x_p, y_p) the pillar's centre). Unlike the paper no pillar or point cap is
applied (no random sampling: the result is deterministic and exact); the pillar feature net reduces
each pillar with a scatter-max, so every point counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FEATURES = 9


@dataclass(frozen=True)
class Grid:
    """The BEV grid: square, centred on (cx, cy) of the body frame (the origin at inference; training
    uses smaller windows elsewhere, aligned with the full grid's cells); flat pillar index = iy * n + ix."""

    extent: float = 70.4  # m, half side: x - cx, y - cy in [-extent, extent)
    pillar: float = 0.4  # m
    z_min: float = -0.5  # m above the ground
    z_max: float = 3.5
    cx: float = 0.0  # m
    cy: float = 0.0

    @property
    def n(self) -> int:
        return round(2 * self.extent / self.pillar)


@dataclass
class Pillars:
    """One sweep's voxelisation: per-point features and pillar ids, and the occupied pillars' cells."""

    features: np.ndarray  # (N, 9) float32
    point_pillar: np.ndarray  # (N,) int64: index into `cells`
    cells: np.ndarray  # (P,) int64: flat BEV index iy * n + ix of each occupied pillar


def voxelise(xyzi: np.ndarray, grid: Grid) -> Pillars:
    """(N, 4) body-frame points -> :class:`Pillars` (points outside the grid or the z band are dropped)."""
    n = grid.n
    p = np.asarray(xyzi, dtype=np.float32)
    ix = np.floor((p[:, 0] - grid.cx + grid.extent) / grid.pillar).astype(np.int64)
    iy = np.floor((p[:, 1] - grid.cy + grid.extent) / grid.pillar).astype(np.int64)
    keep = (ix >= 0) & (ix < n) & (iy >= 0) & (iy < n) & (p[:, 2] >= grid.z_min) & (p[:, 2] < grid.z_max)
    p, ix, iy = p[keep], ix[keep], iy[keep]
    flat = iy * n + ix
    occupied = np.bincount(flat, minlength=n * n)
    cells = np.flatnonzero(occupied)  # sorted flat indices of the occupied pillars
    lookup = np.zeros(n * n, dtype=np.int64)
    lookup[cells] = np.arange(len(cells))
    inv = lookup[flat]
    count = occupied[cells].astype(np.float32)
    mean = np.stack([np.bincount(inv, weights=p[:, k], minlength=len(cells)) for k in range(3)], axis=1)
    mean = (mean / count[:, None]).astype(np.float32)
    cx = ((cells % n) + 0.5) * grid.pillar - grid.extent + grid.cx
    cy = ((cells // n) + 0.5) * grid.pillar - grid.extent + grid.cy
    f = np.empty((len(p), FEATURES), dtype=np.float32)
    f[:, :4] = p
    f[:, 4:7] = p[:, :3] - mean[inv]
    f[:, 7] = p[:, 0] - cx[inv]
    f[:, 8] = p[:, 1] - cy[inv]
    return Pillars(f, inv.astype(np.int64), cells.astype(np.int64))
