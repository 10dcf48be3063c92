"""Space-time collision checking with disk models (paper section II-B, eqs. 12-14).

A vehicle box l x w is covered by n disks centred on its axis. For n = 3 the centres are at
0 and +-l/3 with radius R = sqrt(w^2/4 + l^2/36) (the paper prints R without the square root;
with it each disk circumscribes a third of the box, so the disks cover the rectangle). In
general disk i covers the slice of length l/n around offset (i - (n-1)/2) l/n, radius
sqrt(w^2/4 + (l/2n)^2). Pedestrians are one disk of radius hypot(l, w)/2.

Collision (eq. 14): ||p_ego^i(t_k) - p_obs^j(t_k)|| < R_ego + R_obs (+ margin) for any i, j, k.
The check is exact for the disk model and runs in three vectorised stages, each a sound
over-approximation of the next, so no overlap is ever pruned:
  1. per-track swept bounding box vs the union box of all candidates, then per step: the
     track's position vs that step's union box of candidates;
  2. every candidate at those (step, track) pairs: circles about the box centres that cover all disks;
  3. where they touch, separating slabs along and across the obstacle's axis;
  4. the n x m disk pairs (eq. 13) only where no slab separates them.
"""

from __future__ import annotations

import numpy as np


def disk_model(length, width, n: int = 3, *, pedestrian: bool = False):
    """Disk centre offsets along the heading (..., n) and common radius (...) for boxes l x w."""
    length = np.asarray(length, dtype=float)
    width = np.asarray(width, dtype=float)
    if pedestrian:
        return np.zeros(length.shape + (1,)), 0.5 * np.hypot(length, width)
    if n < 1:
        raise ValueError(f"disk count must be >= 1, got {n}")
    i = np.arange(n) - (n - 1) / 2.0
    offsets = i * (length[..., None] / n)
    radius = np.sqrt(width**2 / 4.0 + (length / (2.0 * n)) ** 2)
    return offsets, radius


def _boxes(x: np.ndarray, y: np.ndarray, pad) -> np.ndarray:
    """Swept axis-aligned boxes (rows, 4) = xmin, xmax, ymin, ymax of each row, padded."""
    pad = np.asarray(pad, dtype=float)
    return np.stack([x.min(axis=1) - pad, x.max(axis=1) + pad, y.min(axis=1) - pad, y.max(axis=1) + pad], axis=1)


def check(
    ex: np.ndarray,
    ey: np.ndarray,
    eyaw: np.ndarray,
    ego_offsets: np.ndarray,
    ego_radius: float,
    tracks,
    margin: float = 0.0,
    ego_cos: np.ndarray | None = None,
    ego_sin: np.ndarray | None = None,
) -> np.ndarray:
    """Collision matrix (N candidates, M tracks) of ego trajectories (N, K) against tracks (M, K).

    `ego_cos`/`ego_sin` (cos and sin of eyaw) may be passed when known. The circle stage works in
    float32 about a local origin (sub-millimetre resolution over kilometres).
    """
    N = ex.shape[0]
    M = tracks.count
    hit = np.zeros((N, M), dtype=bool)
    if N == 0 or M == 0:
        return hit
    ego_bound = float(np.max(np.abs(ego_offsets)) + ego_radius)
    reach = ego_bound + tracks.bound_radius + margin  # (M,)
    # Stage 1: tracks whose swept box comes near the union box of all candidates.
    allbox = np.array([ex.min(), ex.max(), ey.min(), ey.max()])
    tbox = _boxes(tracks.x, tracks.y, reach)
    near = (tbox[:, 0] <= allbox[1]) & (tbox[:, 1] >= allbox[0]) & (tbox[:, 2] <= allbox[3]) & (tbox[:, 3] >= allbox[2])
    ms = np.flatnonzero(near)
    if ms.size == 0:
        return hit
    # Stage 1b: (step, track) pairs whose track position comes near that step's union box of candidates.
    K = ex.shape[1]
    lo_x, hi_x, lo_y, hi_y = ex.min(axis=0), ex.max(axis=0), ey.min(axis=0), ey.max(axis=0)  # (K,)
    txm, tym, rm = tracks.x[ms], tracks.y[ms], reach[ms][:, None]  # (Mr, K)
    pair = (txm + rm >= lo_x) & (txm - rm <= hi_x) & (tym + rm >= lo_y) & (tym - rm <= hi_y)
    pm, pk = np.nonzero(pair)
    if pm.size == 0:
        return hit
    # Stage 2: bounding circles for every candidate at those (step, track) pairs, in float32.
    ox, oy = float(ex[0, 0]), float(ey[0, 0])
    ex32 = (ex[:, pk] - ox).astype(np.float32)  # (N, R)
    ey32 = (ey[:, pk] - oy).astype(np.float32)
    dx = ex32 - (txm[pm, pk] - ox).astype(np.float32)[None, :]
    dy = ey32 - (tym[pm, pk] - oy).astype(np.float32)[None, :]
    close = dx * dx + dy * dy < (reach[ms][pm] ** 2).astype(np.float32)[None, :]
    q = np.flatnonzero(close)
    if q.size == 0:
        return hit
    qn, r = np.divmod(q, pm.size)
    qk = pk[r]
    m_idx = ms[pm[r]]
    flat = qn * K + qk
    tflat = m_idx * K + qk
    # Stage 3: slabs in the obstacle's frame. Every ego disk centre lies within a_e of the ego
    # centre along its heading, every obstacle disk centre on the obstacle's axis within a_o; if
    # either axis separates those sets by more than the radii, no disk pair can touch.
    exq, eyq = ex.ravel()[flat], ey.ravel()[flat]
    if ego_cos is None or ego_sin is None:
        yq = eyaw.ravel()[flat]
        ceq, seq = np.cos(yq), np.sin(yq)
    else:
        ceq, seq = ego_cos.ravel()[flat], ego_sin.ravel()[flat]
    oxq, oyq = tracks.x.ravel()[tflat], tracks.y.ravel()[tflat]
    co, so = tracks.cos_yaw.ravel()[tflat], tracks.sin_yaw.ravel()[tflat]
    rx, ry = exq - oxq, eyq - oyq
    u, w = rx * co + ry * so, -rx * so + ry * co
    cpsi, spsi = ceq * co + seq * so, seq * co - ceq * so  # cos, sin of the relative heading
    a_e = float(np.max(np.abs(ego_offsets)))
    a_o = (tracks.bound_radius - tracks.disk_radius)[m_idx]
    rsum = ego_radius + tracks.disk_radius[m_idx] + margin
    sep = (np.abs(w) - a_e * np.abs(spsi) >= rsum) | (np.abs(u) - a_e * np.abs(cpsi) - a_o >= rsum)
    keep = ~sep
    if not np.any(keep):
        return hit
    qn, m_idx = qn[keep], m_idx[keep]
    u, w, cpsi, spsi, rsum = u[keep], w[keep], cpsi[keep], spsi[keep], rsum[keep]
    # Stage 4: exact disk pairs (eq. 13), in the obstacle's frame.
    eu = u[:, None] + ego_offsets[None, :] * cpsi[:, None]  # (Q, De)
    ew = w[:, None] + ego_offsets[None, :] * spsi[:, None]
    off = tracks.disk_offsets[m_idx]  # (Q, Do), NaN-padded
    du = eu[:, :, None] - off[:, None, :]
    d2 = (du * du + (ew * ew)[:, :, None]).reshape(du.shape[0], -1)
    with np.errstate(invalid="ignore"):
        d2 = np.where(np.isnan(d2), np.inf, d2)
    pair_hit = d2.min(axis=1) < rsum**2
    hit[qn[pair_hit], m_idx[pair_hit]] = True
    return hit
