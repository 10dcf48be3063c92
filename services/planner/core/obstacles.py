"""Obstacle hypotheses resampled onto the plan's time grid ("tracks"), with their disk models.

Each obstacle contributes one track per prediction hypothesis (constant velocity when it has
none). Samples are linearly interpolated onto t_k = k dt (yaw unwrapped), extrapolated at the
last sample's velocity beyond the prediction, and probabilities renormalised to sum to 1.
Tracks at least `p_min` likely are hard constraints; the others only add a risk cost.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from schemas.planner import Obstacle, Prediction
from services.planner.core.collision import disk_model


@dataclass(frozen=True)
class Tracks:
    """M obstacle hypotheses on K time steps; per-track arrays are (M,), trajectories (M, K)."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    obstacle: np.ndarray  # index into the request's obstacle list
    probability: np.ndarray
    hard: np.ndarray  # bool: probability >= p_min
    length: np.ndarray
    width: np.ndarray
    kind: np.ndarray  # str kinds
    disk_offsets: np.ndarray  # (M, D) disk centres along the heading, m (NaN-padded)
    disk_radius: np.ndarray  # (M,) common radius of the track's disks, m
    bound_radius: np.ndarray  # (M,) radius of a circle about the centre covering all disks, m
    ids: list  # obstacle id per obstacle index
    cos_yaw: np.ndarray  # (M, K)
    sin_yaw: np.ndarray  # (M, K)
    disk_first: np.ndarray  # (M,) offset of the first disk, m
    disk_spacing: np.ndarray  # (M,) spacing of the (evenly spaced) disks, m (1 for a single disk)
    disk_last: np.ndarray  # (M,) index of the last disk (n - 1), as float

    @property
    def count(self) -> int:
        return int(self.x.shape[0])


def _resample(t_grid: np.ndarray, dt: float, xs, ys, yaws, v_fallback: float):
    """One hypothesis onto t_grid, constant velocity beyond its last sample."""
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    yaws = np.unwrap(np.asarray(yaws, dtype=float))
    n = xs.size
    tp = dt * np.arange(n)
    x = np.interp(t_grid, tp, xs)
    y = np.interp(t_grid, tp, ys)
    yaw = np.interp(t_grid, tp, yaws)
    beyond = t_grid > tp[-1]
    if np.any(beyond):
        if n >= 2:
            vx, vy = (xs[-1] - xs[-2]) / dt, (ys[-1] - ys[-2]) / dt
        else:
            vx, vy = v_fallback * np.cos(yaws[-1]), v_fallback * np.sin(yaws[-1])
        tail = t_grid[beyond] - tp[-1]
        x[beyond] = xs[-1] + vx * tail
        y[beyond] = ys[-1] + vy * tail
        yaw[beyond] = yaws[-1]
    return x, y, yaw


def _resample_many(t_grid: np.ndarray, dt: float, xs, ys, yaws, v_fallback: np.ndarray):
    """`_resample` of H hypotheses of n samples each at once: (H, K) x, y, yaw, bit for bit the same.

    The sample times dt * arange(n) are common, so the interpolation index and weight of each grid time
    are computed once (np.interp's own arithmetic: slope * (t - t_j) + f_j, f_j itself where t = t_j).
    """
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)  # (H, n)
    yaws = np.unwrap(np.asarray(yaws, dtype=float), axis=1)
    n = xs.shape[1]
    tp = dt * np.arange(n)
    j = np.clip(np.searchsorted(tp, t_grid, side="right") - 1, 0, n - 1)  # tp[j] <= t < tp[j + 1]
    jn = np.minimum(j + 1, n - 1)
    exact = (t_grid <= tp[0]) | (t_grid >= tp[-1]) | (tp[j] == t_grid)
    span = np.where(exact, 1.0, tp[jn] - tp[j])
    off = t_grid - tp[j]

    def interp(f):
        out = (f[:, jn] - f[:, j]) / span * off + f[:, j]
        return np.where(exact, f[:, j], out)

    x, y, yaw = interp(xs), interp(ys), interp(yaws)
    beyond = t_grid > tp[-1]
    if np.any(beyond):
        if n >= 2:
            vx, vy = (xs[:, -1] - xs[:, -2]) / dt, (ys[:, -1] - ys[:, -2]) / dt
        else:
            vx, vy = v_fallback * np.cos(yaws[:, -1]), v_fallback * np.sin(yaws[:, -1])
        tail = t_grid[beyond] - tp[-1]
        x[:, beyond] = xs[:, -1:] + vx[:, None] * tail
        y[:, beyond] = ys[:, -1:] + vy[:, None] * tail
        yaw[:, beyond] = yaws[:, -1:]
    return x, y, yaw


def side_margins(
    obstacles: list[Obstacle],
    ego: tuple[float, float, float],
    *,
    cyclist: float,
    vehicle: float,
    vehicle_speed: float,
) -> list[float]:
    """Lateral safety margin per obstacle (m, each side; the values and reasons are in params.py): `cyclist`
    for cyclists; `vehicle` for vehicles ahead of the ego (centre past the ego's centre) moving its way
    (heading within 45 deg) at `vehicle_speed` (m/s) or faster; none for the rest (oncoming, slow, parked,
    pedestrians, static, and vehicles the ego has drawn level with: widening one beside or behind it only
    turns a pass in a curve into an emergency stop in front of it). `ego` = (x, y, yaw) (m, m, rad)."""
    ex, ey, eyaw = ego
    if not obstacles:
        return []
    kind = np.array([ob.kind for ob in obstacles])
    x, y, yaw, v = (np.array([getattr(ob, f) for ob in obstacles], dtype=float) for f in ("x", "y", "yaw", "v"))
    ahead = (x - ex) * math.cos(eyaw) + (y - ey) * math.sin(eyaw) > 0.0
    same_way = np.cos(yaw - eyaw) > math.cos(math.pi / 4)
    moving_vehicle = (kind == "vehicle") & (v >= vehicle_speed) & same_way & ahead
    return np.where(kind == "cyclist", cyclist, np.where(moving_vehicle, vehicle, 0.0)).tolist()


def build_tracks(
    obstacles: list[Obstacle],
    t_grid: np.ndarray,
    *,
    p_min: float,
    disks: int,
    side_margins: Sequence[float] | None = None,
) -> Tracks:
    """Resample every obstacle's hypotheses (or its constant-velocity motion) onto t_grid.

    The disks of obstacle i are fitted to its box widened by `side_margins[i]` (m) on each side (lateral
    safety margins, chosen by the planner from params.py); `width` keeps the true box for the corridor and
    gap rules.
    """
    K = t_grid.size
    owner, prob, lens, wids, kinds, margins = [], [], [], [], [], []
    cv_rows, cv = [], []
    # Hypotheses with the same sample spacing and count share one time base: resampled together.
    groups: dict[tuple[float, int], list[tuple[int, Prediction, float]]] = {}  # -> (row, hypothesis, speed)
    for i, ob in enumerate(obstacles):
        v = 0.0 if ob.kind == "static" else ob.v
        if ob.predictions:
            total = sum(max(p.probability, 0.0) for p in ob.predictions)
            for p in ob.predictions:
                w = p.probability / total if total > 0 else 1.0 / len(ob.predictions)
                groups.setdefault((float(p.dt), len(p.x)), []).append((len(owner), p, v))
                owner.append(i)
                prob.append(w)
        else:  # constant velocity: all such tracks are computed at once below
            cv_rows.append(len(owner))
            cv.append((ob.x, ob.y, ob.yaw, v))
            owner.append(i)
            prob.append(1.0)
        n_new = len(owner) - len(lens)
        lens += [ob.length] * n_new
        wids += [ob.width] * n_new
        margins += [float(side_margins[i]) if side_margins is not None else 0.0] * n_new
        kinds += [ob.kind] * n_new
    M = len(owner)
    if M == 0:
        empty = np.zeros((0, K))
        return Tracks(
            x=empty,
            y=empty,
            yaw=empty,
            obstacle=np.zeros(0, int),
            probability=np.zeros(0),
            hard=np.zeros(0, bool),
            length=np.zeros(0),
            width=np.zeros(0),
            kind=np.zeros(0, dtype=object),
            disk_offsets=np.zeros((0, 1)),
            disk_radius=np.zeros(0),
            bound_radius=np.zeros(0),
            ids=[],
            cos_yaw=empty,
            sin_yaw=empty,
            disk_first=np.zeros(0),
            disk_spacing=np.ones(0),
            disk_last=np.zeros(0),
        )
    lens_a, wids_a = np.asarray(lens), np.asarray(wids)
    kinds_a = np.asarray(kinds, dtype=object)
    n_disks = np.where(kinds_a == "pedestrian", 1, disks)
    offsets = np.full((M, int(n_disks.max())), np.nan)
    radius = np.empty(M)
    disk_wids = wids_a + 2.0 * np.asarray(margins)
    for k in np.unique(n_disks):
        sel = n_disks == k
        off, r = disk_model(lens_a[sel], disk_wids[sel], int(k), pedestrian=(k == 1))
        offsets[sel, : int(k)] = off
        radius[sel] = r
    bound = np.nanmax(np.abs(offsets), axis=1) + radius
    spacing = offsets[:, 1] - offsets[:, 0] if offsets.shape[1] > 1 else np.ones(M)
    spacing = np.where(n_disks > 1, spacing, 1.0)
    prob_a = np.asarray(prob)
    x_a, y_a, yaw_a = (np.empty((M, K)) for _ in range(3))
    for (dt, _), members in groups.items():
        rows = [m[0] for m in members]
        x_a[rows], y_a[rows], yaw_a[rows] = _resample_many(
            t_grid,
            dt,
            [m[1].x for m in members],
            [m[1].y for m in members],
            [m[1].yaw for m in members],
            np.array([m[2] for m in members], dtype=float),
        )
    if cv_rows:
        ox, oy, oyaw, ov = np.asarray(cv, dtype=float).T
        x_a[cv_rows] = ox[:, None] + (ov * np.cos(oyaw))[:, None] * t_grid
        y_a[cv_rows] = oy[:, None] + (ov * np.sin(oyaw))[:, None] * t_grid
        yaw_a[cv_rows] = oyaw[:, None]
    return Tracks(
        x=x_a,
        y=y_a,
        yaw=yaw_a,
        cos_yaw=np.cos(yaw_a),
        sin_yaw=np.sin(yaw_a),
        obstacle=np.asarray(owner),
        probability=prob_a,
        hard=prob_a >= p_min - 1e-12,
        length=lens_a,
        width=wids_a,
        kind=kinds_a,
        disk_offsets=offsets,
        disk_radius=radius,
        bound_radius=bound,
        ids=[ob.id for ob in obstacles],
        disk_first=offsets[:, 0].copy(),
        disk_spacing=spacing,
        disk_last=(n_disks - 1).astype(float),
    )
