"""Vectorised rollouts for prediction (paper Section III-D): pure pursuit along paths, constant velocity.

:func:`pure_pursuit` integrates a kinematic unicycle (the box centre moving along its yaw, yaw
rate ``v * kappa``) for every hypothesis at once: each step it projects the vehicle onto its
path (a local window search, never moving backwards), takes the path point a speed-dependent
look-ahead ``L_d`` ahead and steers with the pure-pursuit curvature ``kappa = 2 sin(alpha) / L``
(clipped to ``kappa_max``).  Speed follows constant acceleration clipped at 0 (and ``v_max``).
Sample 0 is the actual current pose.
"""

from __future__ import annotations

import numpy as np


def speed_profile(v0: np.ndarray, a: np.ndarray, n: int, dt: float, v_max: float = 40.0) -> np.ndarray:
    """(H, n + 1) speeds ``clip(v0 + a t, 0, v_max)`` at t = k dt."""
    t = np.arange(n + 1) * dt
    return np.clip(np.asarray(v0, float)[:, None] + np.asarray(a, float)[:, None] * t, 0.0, v_max)


def travelled(v0: float, a: float, horizon: float, v_max: float = 40.0) -> float:
    """Distance over ``horizon`` at constant acceleration with the speed kept in [0, v_max]."""
    v0 = min(max(v0, 0.0), v_max)
    if a < 0:
        t = min(horizon, v0 / -a)
    elif a > 0:
        t = min(horizon, (v_max - v0) / a)
    else:
        t = horizon
    d = v0 * t + 0.5 * a * t * t
    return max(0.0, d + (v0 + a * t) * (horizon - t))


def padded_paths(
    px: list[np.ndarray], py: list[np.ndarray], spacing: float, extra: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stack polylines into (H, M) arrays, extending each straight past its end by ``extra``+ points.

    Returns (X, Y, lengths); points past a path's end continue along its last segment every
    ``spacing`` m.
    """
    lens = np.array([len(p) for p in px])
    m = int(lens.max()) + extra
    h = len(px)
    rows = np.repeat(np.arange(h), lens)
    cols = np.arange(int(lens.sum())) - np.repeat(np.cumsum(lens) - lens, lens)
    X = np.empty((h, m))
    Y = np.empty((h, m))
    X[rows, cols] = np.concatenate(px)
    Y[rows, cols] = np.concatenate(py)
    last = lens - 1
    prev = np.maximum(lens - 2, 0)
    r = np.arange(h)
    hx, hy = X[r, last] - X[r, prev], Y[r, last] - Y[r, prev]
    norm = np.hypot(hx, hy)
    single = norm < 1e-9
    hx = np.where(single, 1.0, hx / np.where(single, 1.0, norm))
    hy = np.where(single, 0.0, hy / np.where(single, 1.0, norm))
    j = np.arange(m)[None, :]
    beyond = j >= lens[:, None]
    k = (j - last[:, None]) * spacing
    X = np.where(beyond, X[r, last][:, None] + k * hx[:, None], X)
    Y = np.where(beyond, Y[r, last][:, None] + k * hy[:, None], Y)
    return X, Y, lens


def pure_pursuit(
    X: np.ndarray,
    Y: np.ndarray,
    x0: np.ndarray,
    y0: np.ndarray,
    yaw0: np.ndarray,
    v0: np.ndarray,
    a: np.ndarray,
    n: int,
    dt: float,
    *,
    spacing: float = 1.0,
    ld_gain: float = 0.5,
    ld_min: float = 3.0,
    ld_max: float = 12.0,
    kappa_max: float = 0.35,
    window: int = 10,
    speeds: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll out H hypotheses along paths (X, Y: (H, M), points ~``spacing`` m apart); returns (H, n+1) x, y, yaw.

    ``speeds`` (H, n + 1), when given, is each hypothesis' speed profile (e.g. from
    :mod:`~services.prediction.longitudinal`); otherwise constant acceleration ``a`` from ``v0``.
    """
    h, m = X.shape
    r = np.arange(h)
    v = speed_profile(v0, a, n, dt) if speeds is None else np.asarray(speeds, float)
    x, y, yaw = (np.asarray(q, float).copy() for q in (x0, y0, yaw0))
    out_x, out_y, out_yaw = np.empty((h, n + 1)), np.empty((h, n + 1)), np.empty((h, n + 1))
    out_x[:, 0], out_y[:, 0], out_yaw[:, 0] = x, y, yaw
    first = min(m, 2 * window)
    j = np.argmin((X[:, :first] - x[:, None]) ** 2 + (Y[:, :first] - y[:, None]) ** 2, axis=1)
    offs = np.arange(-1, window)
    for k in range(n):
        cand = np.clip(j[:, None] + offs[None, :], 0, m - 1)
        d2 = (X[r[:, None], cand] - x[:, None]) ** 2 + (Y[r[:, None], cand] - y[:, None]) ** 2
        j = np.maximum(j, cand[r, np.argmin(d2, axis=1)])
        ld = np.clip(ld_gain * v[:, k], ld_min, ld_max)
        t = np.minimum(j + np.ceil(ld / spacing).astype(int), m - 1)
        dx, dy = X[r, t] - x, Y[r, t] - y
        alpha = np.arctan2(dy, dx) - yaw
        dist = np.maximum(np.hypot(dx, dy), 1e-3)
        kappa = np.clip(2.0 * np.sin(alpha) / dist, -kappa_max, kappa_max)
        step = 0.5 * (v[:, k] + v[:, k + 1]) * dt
        dyaw = step * kappa
        mid = yaw + 0.5 * dyaw
        x = x + step * np.cos(mid)
        y = y + step * np.sin(mid)
        yaw = yaw + dyaw
        out_x[:, k + 1], out_y[:, k + 1], out_yaw[:, k + 1] = x, y, yaw
    out_yaw = np.angle(np.exp(1j * out_yaw))
    out_yaw[:, 0] = yaw0  # sample 0 is the actual pose, bit for bit
    return out_x, out_y, out_yaw


def constant_velocity(
    x0: np.ndarray, y0: np.ndarray, yaw0: np.ndarray, v0: np.ndarray, n: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(H, n+1) x, y, yaw moving at constant speed along the current yaw."""
    t = np.arange(n + 1) * dt
    x0, y0, yaw0, v0 = (np.asarray(q, float)[:, None] for q in (x0, y0, yaw0, v0))
    s = v0 * t
    return x0 + s * np.cos(yaw0), y0 + s * np.sin(yaw0), np.broadcast_to(yaw0, s.shape).copy()
