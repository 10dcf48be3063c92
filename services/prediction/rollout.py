"""Vectorised rollouts for prediction (paper Section III-D): pure pursuit along paths, constant velocity.

:func:`pure_pursuit` integrates a kinematic unicycle (the box centre moving along its yaw, yaw
rate ``v * kappa``) for every hypothesis at once: each step it projects the vehicle onto its
path (a local window search, never moving backwards), takes the path point a speed-dependent
look-ahead ``L_d`` ahead and steers with the pure-pursuit curvature ``kappa = 2 sin(alpha) / L``
(clipped to ``kappa_max``).  Speed follows constant acceleration clipped at 0 (and ``v_max``).
Sample 0 is the actual current pose.  The loop over steps works on flat complex arrays (x + iy)
with padded path rows, so each step is a fixed handful of numpy calls with no clipping or 2-D
fancy indexing (same arithmetic as the plain form, bit for bit).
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


def travelled_many(v0: np.ndarray, a: np.ndarray, horizon: float, v_max: float = 40.0) -> np.ndarray:
    """:func:`travelled` for arrays of speeds and accelerations (same arithmetic, element by element)."""
    v0 = np.minimum(np.maximum(np.asarray(v0, float), 0.0), v_max)
    a = np.asarray(a, float)
    safe = np.where(a != 0, a, 1.0)
    t = np.where(
        a < 0, np.minimum(horizon, v0 / -safe), np.where(a > 0, np.minimum(horizon, (v_max - v0) / safe), horizon)
    )
    d = v0 * t + 0.5 * a * t * t
    return np.maximum(0.0, d + (v0 + a * t) * (horizon - t))


def padded_paths(
    px: list[np.ndarray], py: list[np.ndarray], spacing: float, extra: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stack polylines into (H, M) arrays, extending each straight past its end by ``extra``+ points.

    Returns (X, Y, lengths); points past a path's end continue along its last segment every
    ``spacing`` m.
    """
    lens = np.array([len(p) for p in px])
    return padded_flat(np.concatenate(px), np.concatenate(py), lens, spacing, extra)


def padded_flat(
    fx: np.ndarray, fy: np.ndarray, lens: np.ndarray, spacing: float, extra: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`padded_paths` of polylines given end to end (``fx``, ``fy``) with ``lens`` points each."""
    lens = np.asarray(lens, np.int64)
    m = int(lens.max()) + extra
    h = len(lens)
    j = np.arange(m)[None, :]
    beyond = j >= lens[:, None]
    X = np.empty((h, m))
    Y = np.empty((h, m))
    X[~beyond] = fx
    Y[~beyond] = fy
    last = lens - 1
    prev = np.maximum(lens - 2, 0)
    r = np.arange(h)
    hx, hy = X[r, last] - X[r, prev], Y[r, last] - Y[r, prev]
    norm = np.hypot(hx, hy)
    single = norm < 1e-9
    hx = np.where(single, 1.0, hx / np.where(single, 1.0, norm))
    hy = np.where(single, 0.0, hy / np.where(single, 1.0, norm))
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
    v = speed_profile(v0, a, n, dt) if speeds is None else np.asarray(speeds, float)
    x, y, yaw = (np.asarray(q, float).copy() for q in (x0, y0, yaw0))
    # Path points as complex numbers, one padded row per hypothesis: a copy of the first point in
    # front and copies of the last behind, so the search window and the look-ahead point never need
    # clipping (a clipped index reads the same point).  ``jf`` is the flat index of point j.
    look = np.ceil(np.minimum(np.maximum(ld_gain * v[:, :n], ld_min), ld_max) / spacing).astype(np.int64)
    back = max(window, int(look.max(initial=0))) + 1
    P = np.empty((h, m + 1 + back), complex)
    P[:, 1 : m + 1].real, P[:, 1 : m + 1].imag = X, Y
    P[:, :1], P[:, m + 1 :] = P[:, 1:2], P[:, m : m + 1]
    flat = P.ravel()
    stride = m + 1 + back
    first = min(m, 2 * window)
    j = np.argmin((X[:, :first] - x[:, None]) ** 2 + (Y[:, :first] - y[:, None]) ** 2, axis=1)
    jf = np.arange(h) * stride + 1 + j
    offs = np.arange(-1, window)
    lookT = np.ascontiguousarray(look.T)
    stepT = np.ascontiguousarray((0.5 * (v[:, :-1] + v[:, 1:]) * dt).T)
    out_z, out_yaw = np.empty((n + 1, h), complex), np.empty((n + 1, h))
    z = out_z[0]
    z.real, z.imag = x, y
    out_yaw[0] = yaw
    heading, move = np.empty(h, complex), np.empty(h, complex)
    for k in range(n):
        # Projection: nearest of the points j - 1 .. j + window - 1, never moving backwards.
        dd = flat[jf[:, None] + offs] - z[:, None]
        jf = jf + np.maximum(np.argmin(dd.real**2 + dd.imag**2, axis=1) - 1, 0)
        # Pure pursuit towards the point L_d ahead.
        d = flat[jf + lookT[k]] - z
        dx, dy = d.real, d.imag
        alpha = np.arctan2(dy, dx) - yaw
        dist = np.maximum(np.hypot(dx, dy), 1e-3)
        kappa = np.minimum(np.maximum(2.0 * np.sin(alpha) / dist, -kappa_max), kappa_max)
        step = stepT[k]
        dyaw = step * kappa
        mid = yaw + 0.5 * dyaw
        np.cos(mid, out=heading.real)
        np.sin(mid, out=heading.imag)
        # x + step cos(mid), y + step sin(mid): (step + 0i)(c + is) is (step c, step s) exactly.
        np.multiply(heading, step, out=move)
        z = np.add(z, move, out=out_z[k + 1])
        yaw = yaw + dyaw
        out_yaw[k + 1] = yaw
    out_yaw = np.angle(np.exp(1j * out_yaw.T))
    out_yaw[:, 0] = yaw0  # sample 0 is the actual pose, bit for bit
    return np.ascontiguousarray(out_z.real.T), np.ascontiguousarray(out_z.imag.T), out_yaw


def constant_velocity(
    x0: np.ndarray, y0: np.ndarray, yaw0: np.ndarray, v0: np.ndarray, n: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(H, n+1) x, y, yaw moving at constant speed along the current yaw."""
    t = np.arange(n + 1) * dt
    x0, y0, yaw0, v0 = (np.asarray(q, float)[:, None] for q in (x0, y0, yaw0, v0))
    s = v0 * t
    return x0 + s * np.cos(yaw0), y0 + s * np.sin(yaw0), np.broadcast_to(yaw0, s.shape).copy()
