"""Obstacles already inside the ego's clearance envelope at t = 0: tolerate contact that never gets closer.

The space-time check (collision.py, paper eq. 14) rejects a candidate at any step with a disk
overlap. When an obstacle already is (or cannot but come) that close at the start - a perception
box merged from a pedestrian and the van it stands against, reaching into the ego's margin; an
obstacle beside the stopped ego, so that any forward motion slides a disk of the ego past one of
its disks - every candidate is rejected, the planner falls back to a stop, and, the obstacle
staying, the ego never moves again. No candidate can undo the start; what it can choose is not to
make it worse.

Depth. The n equal disks on a vehicle's axis (collision.py) lie inside the capsule of the same
radius around the segment joining the first and last disk centres; the capsule is the envelope the
disks approximate, without their scallops (passing alongside, the disk depth rises and falls with
the disks' phase, the capsule depth stays constant). The capsule depth of the ego against a track
at step k is
    q_k = R_ego + R_obs + margin - dist(ego axis segment, obstacle axis segment)      (m)
(q_k > 0 wherever some disk pair overlaps, eq. 13, since the disks lie in the capsules).

Rule. Tracks with q_0 > 0 at the ego's start pose are "inside the envelope". For them, a step k of
a candidate is tolerated iff the envelope contact has lasted without a break since t = 0 (q_j > 0
for j <= k) and is no deeper than at the start (q_k <= q_0 + tol), both against the predicted
obstacle and against the obstacle held where it is at t = 0 (so the ego never closes in on an
obstacle the prediction merely expects to leave: a pedestrian in front of a creeping ego may stop).
The candidate collides with the track iff some step has a disk overlap (eq. 13) that is not
tolerated: driving into the obstacle (q grows), the obstacle predicted to come closer, or clearing
it and touching it again (a new contact) still rejects; standing, driving alongside at the same
distance or moving away is kept. For every other track (q_0 <= 0 at
the start) nothing changes: the plain check decides, and only the candidates it flagged are
re-examined for the tracks inside the envelope. `tol` absorbs the float32 round-off of the
trajectories (the hot path keeps them about the start, collision.py).
"""

from __future__ import annotations

import numpy as np

START_SLACK = 1e-3
"""m: tracks within this of the envelope at the start pose are examined (a candidate's own t = 0 pose
may differ from the start state by round-off); where a candidate's own q_0 <= 0 the rule is the plain check."""


def _point_segment(px, py, cx, cy, ux, uy, a):
    """Distance from points p to the segments c +- a u (unit u), all broadcastable arrays."""
    rx, ry = px - cx, py - cy
    t = np.clip(rx * ux + ry * uy, -a, a)
    return np.hypot(rx - t * ux, ry - t * uy)


def segment_distance(ax, ay, acos, asin, a_half, bx, by, bcos, bsin, b_half):
    """Distance between the 2-D segments a +- a_half (cos, sin) and b +- b_half (cos, sin), elementwise.

    Zero where they cross; otherwise the least of the four endpoint-to-segment distances (exact in 2-D).
    """
    d = np.minimum(
        np.minimum(
            _point_segment(ax + a_half * acos, ay + a_half * asin, bx, by, bcos, bsin, b_half),
            _point_segment(ax - a_half * acos, ay - a_half * asin, bx, by, bcos, bsin, b_half),
        ),
        np.minimum(
            _point_segment(bx + b_half * bcos, by + b_half * bsin, ax, ay, acos, asin, a_half),
            _point_segment(bx - b_half * bcos, by - b_half * bsin, ax, ay, acos, asin, a_half),
        ),
    )
    # Proper crossing: the endpoints of each segment lie strictly on both sides of the other's line.
    rx, ry = bx - ax, by - ay
    cross_ab = acos * bsin - asin * bcos
    sa1 = acos * (ry + b_half * bsin) - asin * (rx + b_half * bcos)  # side of b's ends w.r.t. line a
    sa2 = acos * (ry - b_half * bsin) - asin * (rx - b_half * bcos)
    sb1 = bcos * (-ry + a_half * asin) - bsin * (-rx + a_half * acos)  # side of a's ends w.r.t. line b
    sb2 = bcos * (-ry - a_half * asin) - bsin * (-rx - a_half * acos)
    crossing = (sa1 * sa2 < 0.0) & (sb1 * sb2 < 0.0) & (cross_ab != 0.0)
    return np.where(crossing, 0.0, d)


def _disk_depth(ex, ey, ecos, esin, ego_offsets, ego_radius, tx, ty, tcos, tsin, t_offsets, t_radius, margin):
    """Eq. 13 depth (...): max over disk pairs of R_ego + R_obs + margin - centre distance; `t_offsets`
    (..., D) NaN-padded, radii `t_radius` (...)."""
    eo = np.asarray(ego_offsets, dtype=float).ravel()
    ecx = ex[..., None] + eo * ecos[..., None]  # (..., n_ego)
    ecy = ey[..., None] + eo * esin[..., None]
    ocx = tx[..., None] + t_offsets * tcos[..., None]  # (..., D)
    ocy = ty[..., None] + t_offsets * tsin[..., None]
    dist = np.hypot(ecx[..., :, None] - ocx[..., None, :], ecy[..., :, None] - ocy[..., None, :])
    depth = (ego_radius + t_radius + margin)[..., None, None] - dist
    return np.max(np.where(np.isnan(depth), -np.inf, depth), axis=(-2, -1))


def start_depth(x0: float, y0: float, yaw0: float, ego_offsets, ego_radius: float, tracks, margin: float, idx=None):
    """Capsule depth q_0 of the tracks `idx` (default all, (M,)) at t = 0 against the ego's start pose."""
    idx = np.arange(tracks.count) if idx is None else idx
    a_e = float(np.max(np.abs(np.asarray(ego_offsets, dtype=float))))
    r_o = tracks.disk_radius[idx]
    dist = segment_distance(
        x0, y0, np.cos(yaw0), np.sin(yaw0), a_e, tracks.x[idx, 0], tracks.y[idx, 0], tracks.cos_yaw[idx, 0],
        tracks.sin_yaw[idx, 0], tracks.bound_radius[idx] - r_o,
    )  # fmt: skip
    return ego_radius + r_o + margin - dist


def violations(disk_depth: np.ndarray, capsule_depth: np.ndarray, tol: float, held=None) -> np.ndarray:
    """(P,) True where some step of the (P, K) rows has a disk overlap that the rule does not tolerate.

    `held` (P, K): the capsule depth against the obstacle held at its t = 0 pose, which must not exceed
    q_0 + tol either (the rule must not rest on the prediction moving the obstacle away).
    """
    q0 = capsule_depth[:, :1]
    unbroken = np.logical_and.accumulate(capsule_depth > 0.0, axis=1)
    tolerated = unbroken & (capsule_depth <= q0 + tol)
    if held is not None:
        tolerated &= held <= q0 + tol
    return np.any((disk_depth > 0.0) & ~tolerated, axis=1)


def tolerate(hits, ex, ey, ego_cos, ego_sin, ego_offsets, ego_radius, tracks, margin, start, tol):
    """Clear the tolerated contacts from the collision matrix hits (N, M) of trajectories (N, K).

    `start` is the ego's (x, y, yaw) at t = 0 in the frame of ex, ey and tracks. Returns the new hit
    matrix, the tracks examined (E,) (within START_SLACK of the envelope at the start), their capsule
    depths q_0 (E,) and a (N, E) mask of the contacts that were tolerated. When no track is near the
    start (the usual case) the cost is one vectorised slab test over the tracks (about 20 us).
    """
    none = np.zeros(0, dtype=np.intp)
    if tracks.count == 0 or hits.shape[0] == 0:
        return hits, none, np.zeros(0), np.zeros((hits.shape[0], 0), dtype=bool)
    x0, y0, yaw0 = start
    a_e = float(np.max(np.abs(np.asarray(ego_offsets, dtype=float))))
    # Sound prefilter (separating slabs in the ego's frame, as collision.py stage 2): the segments are at least
    # |w| - a_o |sin psi| apart across the ego's axis and |u| - a_e - a_o |cos psi| along it.
    c0, s0 = np.cos(yaw0), np.sin(yaw0)
    rx, ry = tracks.x[:, 0] - x0, tracks.y[:, 0] - y0
    co, so = tracks.cos_yaw[:, 0], tracks.sin_yaw[:, 0]
    a_o = tracks.bound_radius - tracks.disk_radius
    across = np.abs(ry * c0 - rx * s0) - a_o * np.abs(so * c0 - co * s0)
    along = np.abs(rx * c0 + ry * s0) - a_e - a_o * np.abs(co * c0 + so * s0)
    reach = ego_radius + tracks.disk_radius + margin + START_SLACK
    near = np.flatnonzero((across < reach) & (along < reach))
    if near.size == 0:
        return hits, none, np.zeros(0), np.zeros((hits.shape[0], 0), dtype=bool)
    q0 = start_depth(x0, y0, yaw0, ego_offsets, ego_radius, tracks, margin, near)
    examined = near[q0 > -START_SLACK]
    q0 = q0[q0 > -START_SLACK]
    tolerated = np.zeros((hits.shape[0], examined.size), dtype=bool)
    rows, cols = np.nonzero(hits[:, examined])
    if rows.size == 0:
        return hits, examined, q0, tolerated
    m = examined[cols]  # (P,) track of each flagged (candidate, track) pair
    px, py = ex[rows].astype(float), ey[rows].astype(float)  # (P, K)
    pc, ps = ego_cos[rows].astype(float), ego_sin[rows].astype(float)
    tx, ty, tc, ts = tracks.x[m], tracks.y[m], tracks.cos_yaw[m], tracks.sin_yaw[m]
    disk = _disk_depth(
        px, py, pc, ps, ego_offsets, ego_radius, tx, ty, tc, ts, tracks.disk_offsets[m][:, None, :],
        tracks.disk_radius[m][:, None], margin,
    )  # fmt: skip
    a_o = a_o[m][:, None]
    rsum = (ego_radius + tracks.disk_radius[m] + margin)[:, None]
    capsule = rsum - segment_distance(px, py, pc, ps, a_e, tx, ty, tc, ts, a_o)
    held = rsum - segment_distance(px, py, pc, ps, a_e, tx[:, :1], ty[:, :1], tc[:, :1], ts[:, :1], a_o)
    keep = ~violations(disk, capsule, tol, held)
    hits = hits.copy()
    hits[rows[keep], m[keep]] = False
    tolerated[rows[keep], cols[keep]] = True
    return hits, examined, q0, tolerated
