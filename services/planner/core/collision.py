"""Space-time collision checking with disk models (paper section II-B, eqs. 12-14).

A vehicle box l x w is covered by n disks centred on its axis. For n = 3 the centres are at
0 and +-l/3 with radius R = sqrt(w^2/4 + l^2/36) (the paper prints R without the square root;
with it each disk circumscribes a third of the box, so the disks cover the rectangle). In
general disk i covers the slice of length l/n around offset (i - (n-1)/2) l/n, radius
sqrt(w^2/4 + (l/2n)^2). Pedestrians are one disk of radius hypot(l, w)/2.

Collision (eq. 14): ||p_ego^i(t_k) - p_obs^j(t_k)|| < R_ego + R_obs (+ margin) for any i, j, k.
The check is exact for the disk model and runs in three vectorised stages, each a sound
over-approximation of the next, so no overlap is ever pruned:
  1. candidates sorted by their final position into G blocks (nearby candidates share a block);
     (track, block, step) triples whose track position comes within reach of the block's box at
     that step (reach = the radius of a circle covering the ego's disks plus the track's);
  2. every member of those blocks, as one (triples, members) float32 array: separating slabs
     along and across the obstacle's axis (every ego disk centre lies within a_e of the ego
     centre along its heading, every obstacle disk centre on the obstacle's axis within a_o);
     the float32 tests keep a 1 mm slack, so rounding cannot prune a touching pair;
  3. the exact disk test (eq. 13) in float64 where no slab separates them: for each ego disk
     only the nearest obstacle disk along the obstacle's axis matters (equal disks evenly spaced
     on a line), so n_ego distances per pair instead of n_ego x n_obs.
Every candidate is checked against every track at every step; the stages only decide sooner.
"""

from __future__ import annotations

import numpy as np

FILTER_SLACK = 1e-3
"""m: the float32 filter stages keep pairs up to this much farther than the exact threshold."""

GROUPS = 8
"""Candidate blocks of stage 1 (at least 16 candidates each)."""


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

    `ego_cos`/`ego_sin` (cos and sin of eyaw) may be passed when known (then eyaw is not used).
    The filter stages work in float32 about a local origin (sub-millimetre resolution over
    kilometres), the exact stage in float64.
    """
    N = ex.shape[0]
    M = tracks.count
    hit = np.zeros((N, M), dtype=bool)
    if N == 0 or M == 0:
        return hit
    K = ex.shape[1]
    f32 = np.float32
    ego_offsets = np.asarray(ego_offsets, dtype=float).ravel()
    a_e = float(np.max(np.abs(ego_offsets)))
    reach = a_e + ego_radius + tracks.bound_radius + margin  # (M,)
    if ego_cos is None or ego_sin is None:
        ego_cos, ego_sin = np.cos(eyaw), np.sin(eyaw)
    # Candidates in G blocks of B, sorted by their final x then y (nearby candidates share a block),
    # as (K, G*B) float32 copies about a local origin (rows of a step gather contiguously).
    G = max(1, min(GROUPS, N // 16))
    B = -(-N // G)
    ox, oy = float(ex[0, 0]), float(ey[0, 0])
    order = np.lexsort((ey[:, -1], ex[:, -1]))
    if G * B > N:
        order = np.concatenate([order, np.full(G * B - N, order[-1])])
    exT = (ex[order].T - ox).astype(f32)  # (K, G*B)
    eyT = (ey[order].T - oy).astype(f32)
    exG, eyG = exT.reshape(K, G, B), eyT.reshape(K, G, B)
    # Stage 1: (track, block, step) triples within reach of the block's box at that step.
    tx, ty = tracks.x - ox, tracks.y - oy  # (M, K)
    rm = (reach + FILTER_SLACK)[:, None, None]
    bx0, bx1 = exG.min(axis=2).T, exG.max(axis=2).T  # (G, K)
    by0, by1 = eyG.min(axis=2).T, eyG.max(axis=2).T
    txm, tym = tx[:, None, :], ty[:, None, :]
    pair = (txm + rm >= bx0) & (txm - rm <= bx1) & (tym + rm >= by0) & (tym - rm <= by1)  # (M, G, K)
    pm, pg, pk = np.nonzero(pair)
    if pm.size == 0:
        return hit
    # Stage 2: slabs in each triple's obstacle frame, (triples, block members) at once.
    co = tracks.cos_yaw[pm, pk].astype(f32)[:, None]
    so = tracks.sin_yaw[pm, pk].astype(f32)[:, None]
    dx = exG[pk, pg]
    dx -= tx[pm, pk].astype(f32)[:, None]
    dy = eyG[pk, pg]
    dy -= ty[pm, pk].astype(f32)[:, None]
    ce = ego_cos[order].T.astype(f32).reshape(K, G, B)[pk, pg]
    se = ego_sin[order].T.astype(f32).reshape(K, G, B)[pk, pg]
    rsum = ego_radius + tracks.disk_radius[pm] + margin  # (R,)
    lim = (rsum + FILTER_SLACK).astype(f32)[:, None]
    a_o = (tracks.bound_radius - tracks.disk_radius)[pm].astype(f32)[:, None]
    ae = f32(a_e)
    w = dy * co
    w -= dx * so
    np.abs(w, out=w)
    sps = se * co
    sps -= ce * so
    np.abs(sps, out=sps)
    sps *= ae
    w -= sps
    keep = w < lim
    u = dx * co
    u += dy * so
    np.abs(u, out=u)
    cps = ce * co
    cps += se * so
    np.abs(cps, out=cps)
    cps *= ae
    u -= cps
    u -= a_o
    keep &= u < lim
    q = np.flatnonzero(keep)
    if q.size == 0:
        return hit
    r = q // B
    qn = order[pg[r] * B + (q - r * B)]
    # Stage 3: exact disk pairs (eq. 13) in float64, in the obstacle's frame.
    qk, qm = pk[r], pm[r]
    flat = qn * K + qk
    tflat = qm * K + qk
    rx = ex.ravel()[flat] - tracks.x.ravel()[tflat]
    ry = ey.ravel()[flat] - tracks.y.ravel()[tflat]
    ce = ego_cos.ravel()[flat].astype(float)
    se = ego_sin.ravel()[flat].astype(float)
    co, so = tracks.cos_yaw.ravel()[tflat], tracks.sin_yaw.ravel()[tflat]
    u, w = rx * co + ry * so, -rx * so + ry * co
    cpsi, spsi = ce * co + se * so, se * co - ce * so  # cos, sin of the relative heading
    first, spacing, last = tracks.disk_first[qm], tracks.disk_spacing[qm], tracks.disk_last[qm]
    offsets = tracks.disk_offsets.ravel()
    base = qm * tracks.disk_offsets.shape[1]
    best = np.full(q.size, np.inf)
    for o in ego_offsets:
        eu = u + o * cpsi
        ew = w + o * spsi
        j = np.clip(np.rint((eu - first) / spacing), 0.0, last).astype(np.intp)  # nearest obstacle disk
        du = eu - offsets[base + j]
        np.minimum(best, du * du + ew * ew, out=best)
    rs = rsum[r]
    pair_hit = best < rs * rs
    hit[qn[pair_hit], qm[pair_hit]] = True
    return hit
