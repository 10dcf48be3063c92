"""Reference line and Frenet frame: spline through a polyline, arc length, heading, curvature,
and Cartesian <-> Frenet conversion of full motion states.

The polyline is interpolated by a cubic spline in chord length, re-parameterised by true arc
length s (numerical integration), and tabulated every `step` metres for the vectorised hot path
(O(1) lookup by index). Conversions follow Werling et al. (ICRA 2010) / the Frenet kinematics:

    p(s, d)   = r(s) + d n(s)                         (position)
    dp/dt     = s' (1 - k d) t + d' n                 (velocity; ' = time derivative here)
    d2p/dt2   = [s''(1 - k d) - s'(k_s s' d + 2 k d')] t + [d'' + k s'^2 (1 - k d)] n

with t, n the unit tangent and left normal of the reference line, k its curvature and
k_s = dk/ds. Beyond both ends the line is extended straight along its end headings.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dgtsv

STANDSTILL_SPEED = 0.01
"""Below this speed (m/s) a sample counts as standing still: its heading is not the direction of motion."""


class ReferencePathError(ValueError):
    """The polyline cannot define a reference line (too short, duplicate points, ...)."""


@dataclass(frozen=True)
class FrenetState:
    """Frenet state of a point moving in time: s, s', s'' (m, m/s, m/s^2); d, d', d'' (m, m/s, m/s^2).

    Time derivatives. The arc-length derivatives used by some texts are d_prime = d'/s' and
    d_pprime = (d'' - d_prime s'') / s'^2 (see `lateral_arc_derivatives`).
    """

    s: np.ndarray | float
    s_dot: np.ndarray | float
    s_ddot: np.ndarray | float
    d: np.ndarray | float
    d_dot: np.ndarray | float
    d_ddot: np.ndarray | float


@dataclass(frozen=True)
class CartesianState:
    """Cartesian state: position (m), heading (rad), speed (m/s), tangential accel (m/s^2), curvature (1/m)."""

    x: np.ndarray | float
    y: np.ndarray | float
    yaw: np.ndarray | float
    v: np.ndarray | float
    a: np.ndarray | float
    kappa: np.ndarray | float


def lateral_arc_derivatives(s_dot, s_ddot, d_dot, d_ddot):
    """d_s = dd/ds and d_ss = d2d/ds2 from time derivatives (undefined at s' = 0)."""
    d_s = d_dot / s_dot
    d_ss = (d_ddot - d_s * s_ddot) / s_dot**2
    return d_s, d_ss


class NaturalCubic:
    """Natural cubic spline through (u_i, y_i): second derivative zero at both ends (a line for 2 points).

    Second derivatives M from the tridiagonal system h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1}
    = 6 (dy_i / h_i - dy_{i-1} / h_{i-1}); each interval is then a cubic in t = u - u_i.
    y may be (c, n): c splines on the same knots, evaluated together (values then (c, ...)).
    """

    def __init__(self, u: np.ndarray, y: np.ndarray, m: np.ndarray | None = None):
        self.knots = u
        if m is None:
            m = natural_moments(u, y.reshape(-1, u.size).T).T.reshape(y.shape)
        h = np.diff(u)
        coef = np.empty((4,) + y.shape[:-1] + (u.size - 1,))
        coef[0] = y[..., :-1]
        coef[1] = np.diff(y) / h - h * (2.0 * m[..., :-1] + m[..., 1:]) / 6.0
        coef[2] = 0.5 * m[..., :-1]
        coef[3] = np.diff(m) / (6.0 * h)
        self._coef = coef
        self.c0, self.c1, self.c2, self.c3 = coef

    def row(self, j: int) -> NaturalCubic:
        """Spline j of a stacked (c, n) spline, sharing its coefficients."""
        out = NaturalCubic.__new__(NaturalCubic)
        out.knots, out._coef = self.knots, self._coef[:, j]
        out.c0, out.c1, out.c2, out.c3 = out._coef
        return out

    def interval(self, u):
        """Index of the knot interval of u and the local parameter t = u - u_i."""
        i = np.minimum(np.maximum(np.searchsorted(self.knots, u, side="right") - 1, 0), self.knots.size - 2)
        return i, u - self.knots.take(i)

    def interval_sorted(self, u: np.ndarray):
        """`interval` for a 1-D non-decreasing u (a dense grid): the same integers, counted the other way.

        #knots <= u_j is the number of knots k whose first grid index not below them,
        searchsorted(u, knot_k, 'left'), is <= j: one search per knot instead of one per grid point.
        """
        first = np.searchsorted(u, self.knots, side="left")
        count = np.cumsum(np.bincount(first, minlength=u.size + 1)[: u.size])
        i = np.minimum(np.maximum(count - 1, 0), self.knots.size - 2)
        return i, u - self.knots.take(i)

    def derivatives(self, u, at=None):
        """Value and first three derivatives at u (clamped to the knot range's end intervals).

        `at` = interval(u) when already known (splines sharing the knots share it).
        """
        i, t = self.interval(u) if at is None else at
        c0, c1, c2, c3 = self._coef.take(i, axis=-1)
        f = c0 + t * (c1 + t * (c2 + t * c3))
        f1 = c1 + t * (2.0 * c2 + 3.0 * c3 * t)
        f2 = 2.0 * c2 + 6.0 * c3 * t
        return f, f1, f2, 6.0 * c3 + 0.0 * t

    def first_derivative(self, u, at=None):
        """dy/du at u (as `derivatives(u)[1]`, without the other terms)."""
        i, t = self.interval(u) if at is None else at
        c1, c2, c3 = self._coef[1:].take(i, axis=-1)
        return c1 + t * (2.0 * c2 + 3.0 * c3 * t)


def natural_moments(u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Second derivatives (n, c) of natural cubic splines through the columns of y (n, c), one banded solve."""
    h = np.diff(u)
    n = u.size
    m = np.zeros(y.shape)
    if n > 2:
        slope = np.diff(y, axis=0) / h[:, None]
        diag = 2.0 * (h[:-1] + h[1:])
        rhs = 6.0 * np.diff(slope, axis=0)
        if n > 3:
            # LAPACK's tridiagonal solver, as solve_banded((1, 1), ab, rhs) calls it, without its input
            # checks (sub- and super-diagonal are both h[1:-1]; dgtsv works on copies).
            off = h[1:-1]
            *_, sol, info = dgtsv(off, diag, off, rhs)
            if info != 0:
                raise LinAlgError("singular matrix")
            m[1:-1] = sol
        else:
            m[1:-1] = rhs / diag[:, None]  # one unknown: solve_banded divides by the diagonal
    return m


def _grid(stop: float, n: int) -> np.ndarray:
    """np.linspace(0.0, stop, n) for n >= 2, as numpy computes it (arange * step, exact end), without its
    argument handling."""
    g = np.arange(n, dtype=float)
    g *= stop / (n - 1)
    g[-1] = stop
    return g


def _forward_diff(c: np.ndarray) -> np.ndarray:
    """np.append(np.diff(c), 0) along the last axis (of every row at once for a 2-D c)."""
    out = np.empty_like(c)
    np.subtract(c[..., 1:], c[..., :-1], out=out[..., :-1])
    out[..., -1] = 0
    return out


def _unwrap(h: np.ndarray) -> np.ndarray:
    """np.unwrap, without its work where no step reaches pi (the dense table of a smooth line)."""
    if h.size < 2 or np.max(np.abs(np.diff(h))) < np.pi:
        return h
    return np.unwrap(h)


@dataclass(frozen=True)
class TableView:
    """The dense table as arrays of one dtype (x, y shifted by an origin), for linear interpolation.

    With `tab`/`slope_tab` (the columns as rows of one (7, N) array) a lookup of several columns
    gathers all rows at once: the same numbers, a few numpy calls instead of two per column.
    """

    cols: tuple  # x, y, heading, cos, sin, kappa, dkappa
    slopes: tuple  # forward differences of cols
    s0: np.generic
    inv_step: np.generic
    n_last: int
    tab: np.ndarray | None = None  # (7, N): cols stacked, or None
    slope_tab: np.ndarray | None = None  # (7, N): slopes stacked

    @staticmethod
    def stacked(tab: np.ndarray, slope_tab: np.ndarray, s0, inv_step) -> TableView:
        """A view over (7, N) column and slope arrays (rows shared, not copied)."""
        return TableView(tuple(tab), tuple(slope_tab), s0, inv_step, tab.shape[1] - 2, tab, slope_tab)

    @staticmethod
    def of(line: ReferenceLine, origin_x: float, origin_y: float, dtype) -> TableView:
        """The view computed column by column (the reference for the faster construction in ReferenceLine)."""
        h = line.table_heading
        cols = [
            line.table_x - origin_x,
            line.table_y - origin_y,
            h,
            np.cos(h),
            np.sin(h),
            line.table_kappa,
            line.table_dkappa,
        ]
        cols = tuple(np.asarray(c, dtype=dtype) for c in cols)
        slopes = tuple(np.append(np.diff(c), c.dtype.type(0)) for c in cols)
        return TableView(cols, slopes, dtype(line.table_s[0]), dtype(1.0 / line.step), line.table_s.size - 2)

    def shifted(self, line: ReferenceLine, origin_x: float, origin_y: float) -> TableView:
        """This view with x, y relative to another origin (the other columns are shared, not copied)."""
        dtype = self.cols[0].dtype
        if self.tab is not None:
            xy = np.empty((2, self.tab.shape[1]), dtype=dtype)
            xy[0] = line.table_x - origin_x
            xy[1] = line.table_y - origin_y
            tab = np.concatenate([xy, self.tab[2:]])
            slope_tab = np.concatenate([_forward_diff(xy), self.slope_tab[2:]])
            return TableView.stacked(tab, slope_tab, self.s0, self.inv_step)
        xy = tuple(np.asarray(c - o, dtype=dtype) for c, o in ((line.table_x, origin_x), (line.table_y, origin_y)))
        xy_slopes = tuple(_forward_diff(c) for c in xy)
        return TableView(xy + self.cols[2:], xy_slopes + self.slopes[2:], self.s0, self.inv_step, self.n_last)

    def sample_frame(self, s, columns=(0, 1, 2, 3, 4, 5, 6)):
        """x, y, heading, cos, sin, kappa, dkappa at arc lengths s (any shape), in this view's dtype
        (or only the `columns` asked for, in that order)."""
        f = (s - self.s0) * self.inv_step
        i = np.clip(f.astype(np.intp), 0, self.n_last)
        w = f - i.astype(f.dtype)
        if self.tab is not None and len(columns) > 2:
            out = self.tab.take(i, axis=1) + w * self.slope_tab.take(i, axis=1)
            return tuple(out[c] for c in columns)
        return tuple(np.take(self.cols[c], i) + w * np.take(self.slopes[c], i) for c in columns)


class ReferenceLine:
    """A smooth reference line through a polyline, with a dense arc-length table."""

    def __init__(self, x, y, *, step: float = 0.1, extension: float = 200.0, min_spacing: float = 1e-3):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if x.ndim != 1 or y.ndim != 1 or x.shape != y.shape:
            raise ReferencePathError("reference_path: x and y must be 1-D arrays of equal length")
        if x.size < 2:
            raise ReferencePathError(f"reference_path: needs at least 2 points, got {x.size}")
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            raise ReferencePathError("reference_path: contains NaN or inf")
        seg = np.hypot(np.diff(x), np.diff(y))
        bad = np.flatnonzero(seg < min_spacing)
        if bad.size:
            raise ReferencePathError(
                f"reference_path: points {bad[0]} and {bad[0] + 1} coincide (spacing < {min_spacing} m)"
            )
        u = np.concatenate([[0.0], np.cumsum(seg)])
        m = natural_moments(u, np.stack([x, y], axis=1))  # x and y share the knots: one solve
        sxy = NaturalCubic(u, np.stack([x, y]), m.T)  # x and y evaluated together
        sx, sy = sxy.row(0), sxy.row(1)
        # Arc length of the spline by dense trapezoidal integration of |r'(u)|; s <-> u by
        # interpolation of that table (u is within 1e-3 of s, so the map is smooth and near identity).
        n_fine = max(int(u[-1] / 0.05) + 2, 16)
        uf = _grid(float(u[-1]), n_fine)
        dxy = sxy.first_derivative(uf, sx.interval_sorted(uf))
        speed = np.hypot(dxy[0], dxy[1])
        sf = np.empty(n_fine)
        sf[0] = 0.0
        np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(uf), out=sf[1:])
        self.length = float(sf[-1])
        self.input_s = np.interp(u, uf, sf)
        """Arc length of each input polyline point (the spline passes through them)."""
        self._xy, self._x, self._y, self._sf, self._uf = sxy, sx, sy, sf, uf
        self.step = float(step)
        self.extension = float(extension)
        self._views: dict = {}
        self._tabulate()

    # ----------------------------------------------------------------- exact spline
    def _spline_eval(self, s, *, grid: bool = False):
        """x, y, heading, curvature, dcurvature/ds of the spline at s within [0, length].

        Derivatives are taken in the chord parameter u; curvature is parameter-invariant and
        dkappa/ds = (dkappa/du) / |r'(u)|. `grid`: s is a non-decreasing 1-D grid within [0, length].
        """
        if grid:
            u = np.interp(s, self._sf, self._uf)
            at = self._x.interval_sorted(u)
        else:
            s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
            u = np.interp(s, self._sf, self._uf)
            at = self._x.interval(u)
        (x, y), (dx, dy), (ddx, ddy), (dddx, dddy) = self._xy.derivatives(u, at)
        q = dx * dx + dy * dy
        num = dx * ddy - dy * ddx
        kappa = num / q**1.5
        dnum = dx * dddy - dy * dddx
        dq = 2.0 * (dx * ddx + dy * ddy)
        dkappa = (dnum * q - 1.5 * num * dq) / q**2.5 / np.sqrt(q)
        return x, y, np.arctan2(dy, dx), kappa, dkappa

    def _tabulate(self):
        """Dense table from -extension to length + extension; straight beyond the ends.

        The columns (x, y, heading, cos, sin, kappa, dkappa) are the rows of one (7, N) array, so the
        forward differences and the dtype conversions of `view` are one operation for all of them;
        cos and sin are evaluated on the spline part only (the extensions repeat its end values).
        The numbers are those of `TableView.of(self, 0, 0, float64)`.
        """
        n_in = int(np.ceil(self.length / self.step)) + 1
        s_in = _grid(self.length, n_in)
        self.step = float(s_in[1] - s_in[0]) if n_in > 1 else self.step
        n_ext = int(np.ceil(self.extension / self.step))
        s_pre = -self.step * np.arange(n_ext, 0, -1)
        s_post = self.length + self.step * np.arange(1, n_ext + 1)
        x, y, h, k, dk = self._spline_eval(s_in, grid=True)
        h = _unwrap(h)
        h0, h1 = h[0], h[-1]
        a, b = n_ext, n_ext + n_in
        tab = np.empty((7, b + n_ext))
        tab[0, :a] = x[0] + s_pre * np.cos(h0)
        tab[0, a:b] = x
        tab[0, b:] = x[-1] + (s_post - self.length) * np.cos(h1)
        tab[1, :a] = y[0] + s_pre * np.sin(h0)
        tab[1, a:b] = y
        tab[1, b:] = y[-1] + (s_post - self.length) * np.sin(h1)
        tab[2, a:b] = h
        np.cos(h, out=tab[3, a:b])
        np.sin(h, out=tab[4, a:b])
        tab[5, a:b] = k
        tab[6, a:b] = dk
        tab[2:, :a] = tab[2:, a : a + 1]
        tab[5:, :a] = 0.0
        tab[2:, b:] = tab[2:, b - 1 : b]
        tab[5:, b:] = 0.0
        self.table_s = np.concatenate([s_pre, s_in, s_post])
        self.table_x, self.table_y, self.table_heading = tab[0], tab[1], tab[2]
        self.table_kappa, self.table_dkappa = tab[5], tab[6]
        self._s0 = float(self.table_s[0])
        self._tab = tab
        self._table = TableView.stacked(
            tab, _forward_diff(tab), np.float64(self.table_s[0]), np.float64(1.0 / self.step)
        )

    # ----------------------------------------------------------------- fast lookup
    def sample(self, s):
        """Reference point at arc length s (vectorised): x, y, heading, kappa, dkappa.

        Linear interpolation of the dense table (the hot path); straight lines beyond the ends.
        """
        x, y, h, _, _, k, dk = self.sample_frame(s)
        return x, y, h, k, dk

    def heading_at(self, s):
        """The heading column of `sample` alone (table interpolation)."""
        return self._table.sample_frame(np.asarray(s, dtype=float), (2,))[0]

    def sample_frame(self, s):
        """As `sample`, plus cos and sin of the heading (interpolated, so no trigonometry per point)."""
        return self._table.sample_frame(np.asarray(s, dtype=float))

    def view(self, origin_x: float, origin_y: float, dtype=np.float32) -> TableView:
        """The table in another dtype with x, y relative to an origin (float32 hot paths keep mm precision).

        The origin-independent columns are converted once per line and dtype and then shared.
        """
        key = np.dtype(dtype)
        base = self._views.get(key)
        if base is None:
            # The columns of the float64 table, converted (the same numbers as converting each one).
            tab = self._tab.astype(dtype)
            base = TableView.stacked(tab, _forward_diff(tab), key.type(self.table_s[0]), key.type(1.0 / self.step))
            self._views[key] = base
        return base.shifted(self, origin_x, origin_y)

    def _exact_point(self, s: float):
        """`exact` for one arc length, in Python floats (a single point pays no per-array overhead)."""
        L = self.length
        if s < 0.0 or s > L:
            x0, y0, h0 = self._end_pose(s > L)
            ds = s if s < 0.0 else s - L
            return x0 + ds * math.cos(h0), y0 + ds * math.sin(h0), h0, 0.0, 0.0
        sf, uf = self._sf, self._uf
        j = min(max(int(np.searchsorted(sf, s, side="right")) - 1, 0), sf.size - 2)
        slope = (uf[j + 1] - uf[j]) / (sf[j + 1] - sf[j])  # np.interp's formula
        u = float(uf[-1]) if s == sf[-1] else float(slope * (s - sf[j]) + uf[j])
        kn = self._x.knots
        i = min(max(int(np.searchsorted(kn, u, side="right")) - 1, 0), self._x.c0.size - 1)
        t = u - float(kn[i])
        out = []
        for sp in (self._x, self._y):
            c0, c1, c2, c3 = float(sp.c0[i]), float(sp.c1[i]), float(sp.c2[i]), float(sp.c3[i])
            out.append(
                (
                    c0 + t * (c1 + t * (c2 + t * c3)),
                    c1 + t * (2.0 * c2 + 3.0 * c3 * t),
                    2.0 * c2 + 6.0 * c3 * t,
                    6.0 * c3,
                )
            )
        (x, dx, ddx, dddx), (y, dy, ddy, dddy) = out
        q = dx * dx + dy * dy
        num = dx * ddy - dy * ddx
        kappa = num / q**1.5
        dnum = dx * dddy - dy * dddx
        dq = 2.0 * (dx * ddx + dy * ddy)
        dkappa = (dnum * q - 1.5 * num * dq) / q**2.5 / math.sqrt(q)
        return x, y, math.atan2(dy, dx), kappa, dkappa

    def _end_pose(self, at_end: bool):
        """x, y, heading of the spline at s = 0 or s = length (cached)."""
        key = "_pose_end" if at_end else "_pose_start"
        pose = self.__dict__.get(key)
        if pose is None:
            x, y, h, _, _ = self._spline_eval(self.length if at_end else 0.0)
            pose = self.__dict__[key] = (float(x), float(y), float(h))
        return pose

    def _project_point(self, px: float, py: float, cs, cx, cy):
        """`project` of one point against the exact line, in Python floats."""
        s = float(cs[int(np.argmin((px - cx) ** 2 + (py - cy) ** 2))])
        L = self.length
        for _ in range(10):
            rx, ry, h, k, _ = self._exact_point(s)
            c, sn = math.cos(h), math.sin(h)
            ex, ey = px - rx, py - ry
            along = ex * c + ey * sn
            lat = -ex * sn + ey * c
            denom = 1.0 - k * lat
            if abs(denom) < 0.05:
                denom = math.copysign(0.05, denom + 1e-12)
            ds = along / denom
            if 0.0 < s < L:
                ds = min(max(ds, -2.0), 2.0)
            s = s + ds
            if abs(ds) < 1e-12:
                break
        rx, ry, h, _, _ = self._exact_point(s)
        return s, -(px - rx) * math.sin(h) + (py - ry) * math.cos(h)

    def exact(self, s):
        """Reference point from the spline itself (inside) or the straight extensions (outside)."""
        s = np.asarray(s, dtype=float)
        x, y, h, k, dk = self._spline_eval(s)
        before, after = s < 0.0, s > self.length
        if np.any(before) or np.any(after):
            x0, y0, h0, _, _ = self._spline_eval(0.0)
            x1, y1, h1, _, _ = self._spline_eval(self.length)
            x = np.where(before, x0 + s * np.cos(h0), np.where(after, x1 + (s - self.length) * np.cos(h1), x))
            y = np.where(before, y0 + s * np.sin(h0), np.where(after, y1 + (s - self.length) * np.sin(h1), y))
            h = np.where(before, h0, np.where(after, h1, h))
            k = np.where(before | after, 0.0, k)
            dk = np.where(before | after, 0.0, dk)
        return x, y, h, k, dk

    def _frame(self, s, exact: bool):
        """x, y, cos(heading), sin(heading), kappa at s, exact or from the table."""
        if exact:
            x, y, h, k, _ = self.exact(s)
            return x, y, np.cos(h), np.sin(h), k
        return self._table.sample_frame(np.asarray(s, dtype=float), (0, 1, 3, 4, 5))

    # ----------------------------------------------------------------- projection
    def project(self, x, y, *, exact: bool = True, s_hint=None, window: float | None = None):
        """Arc length s and signed lateral offset d (left > 0) of points (vectorised).

        The nearest vertex of a 2 m subsample of the table (within `s_hint` +- `window` when given,
        for paths that come back near themselves), then Newton iterations on (p - r(s)) . t(s) = 0
        against the exact line (or the table when `exact` is False).
        """
        px = np.atleast_1d(np.asarray(x, dtype=float)).ravel()
        py = np.atleast_1d(np.asarray(y, dtype=float)).ravel()
        # Coarse: nearest vertex of a ~2 m subsample of the table (restricted to the window).
        ts, tx, ty = self.table_s, self.table_x, self.table_y
        if s_hint is not None and window is not None:
            lo = max(int(np.searchsorted(ts, float(s_hint) - window)), 0)
            hi = min(int(np.searchsorted(ts, float(s_hint) + window)) + 1, ts.size)
            ts, tx, ty = ts[lo:hi], tx[lo:hi], ty[lo:hi]
        stride = max(1, round(2.0 / self.step))
        cs, cx, cy = ts[::stride], tx[::stride], ty[::stride]
        if exact and px.size == 1:
            s1, d1 = self._project_point(float(px[0]), float(py[0]), cs, cx, cy)
            return np.array([s1]), np.array([d1])
        s = np.empty(px.size)
        # argmin_j |p - c_j|^2 = argmin_j (|c_j|^2 - 2 p . c_j): one matrix product, about a local
        # origin so that the squares stay small (a tie between equidistant vertices only changes
        # where Newton starts).
        ox, oy = float(cx[0]), float(cy[0])
        cm = np.stack([cx - ox, cy - oy])  # (2, C)
        cc = 0.5 * (cm[0] * cm[0] + cm[1] * cm[1])
        pts = np.stack([px - ox, py - oy], axis=1)  # (P, 2)
        rows = max(1, 262_144 // max(cs.size, 1))
        for a in range(0, px.size, rows):
            b = min(a + rows, px.size)
            dist = pts[a:b] @ cm
            np.subtract(cc, dist, out=dist)  # in place: one (rows, C) temporary less
            s[a:b] = cs[np.argmin(dist, axis=1)]
        # Newton on the points not yet converged only (most need 3-4 steps, a few up to 10): a point stops
        # once its own step is below the tolerance.
        tol = 1e-12 if exact else 1e-7
        active = np.arange(px.size)
        qx, qy, sa = px, py, s
        for _ in range(10):
            rx, ry, c, sn, k = self._frame(sa, exact)
            ex, ey = qx - rx, qy - ry
            along = ex * c + ey * sn
            lat = -ex * sn + ey * c
            denom = 1.0 - k * lat
            denom = np.where(np.abs(denom) < 0.05, np.sign(denom + 1e-12) * 0.05, denom)
            ds = along / denom
            # Damp steps on the curved part; past the ends the extension is straight, one step is exact.
            inside = (sa > 0.0) & (sa < self.length)
            ds = np.where(inside, np.clip(ds, -2.0, 2.0), ds)
            sa = sa + ds
            s[active] = sa
            going = np.abs(ds) >= tol
            if not going.any():
                break
            if not going.all():
                active, qx, qy, sa = active[going], qx[going], qy[going], sa[going]
        rx, ry, c, sn, _ = self._frame(s, exact)
        d = -(px - rx) * sn + (py - ry) * c
        return s, d

    # ----------------------------------------------------------------- conversions
    def to_cartesian(self, fs: FrenetState, *, exact: bool = False, ref=None) -> CartesianState:
        """Frenet state -> Cartesian state (vectorised over any shape); `ref` = precomputed sample_frame(s).

        The result also carries `cos_rel`, `sin_rel`: cos and sin of the heading relative to the line.
        """
        s = np.asarray(fs.s, dtype=float)
        if ref is None:
            if exact:
                rx, ry, rh, rk, rdk = self.exact(s)
                cos_h, sin_h = np.cos(rh), np.sin(rh)
            else:
                rx, ry, rh, cos_h, sin_h, rk, rdk = self.sample_frame(s)
        else:
            rx, ry, rh, cos_h, sin_h, rk, rdk = ref
        d, sd, sdd, dd, ddd = fs.d, fs.s_dot, fs.s_ddot, fs.d_dot, fs.d_ddot
        x = rx - d * sin_h
        y = ry + d * cos_h
        one_kd = 1.0 - rk * d
        vt = sd * one_kd  # velocity along the reference tangent
        vn = dd  # velocity along the normal
        at = sdd * one_kd - sd * (rdk * sd * d + 2.0 * rk * dd)
        an = ddd + rk * sd * sd * one_kd
        v = np.sqrt(vt * vt + vn * vn)
        moving = v > STANDSTILL_SPEED
        v_safe = np.where(moving, v, 1.0)
        # Heading is the direction of motion; at standstill the direction it starts to move in,
        # else the line's (callers with a known heading fill standstill samples themselves).
        rel = np.where(moving, np.arctan2(vn, vt), np.where(at > 1e-9, np.arctan2(an, at), 0.0))
        yaw = rh + rel
        a = np.where(moving, (vt * at + vn * an) / v_safe, at)
        kappa = np.where(moving, (vt * an - vn * at) / v_safe**3, rk / np.where(np.abs(one_kd) > 1e-9, one_kd, 1.0))
        out = CartesianState(x=x, y=y, yaw=yaw, v=v, a=a, kappa=kappa)
        object.__setattr__(out, "cos_rel", np.where(moving, vt / v_safe, 1.0))
        object.__setattr__(out, "sin_rel", np.where(moving, vn / v_safe, 0.0))
        return out

    def to_frenet(self, cs: CartesianState, *, s_hint=None, window: float | None = None) -> FrenetState:
        """Cartesian state -> Frenet state (time derivatives). Valid where 1 - k d > 0."""
        s, d = self.project(cs.x, cs.y, s_hint=s_hint, window=window)
        if s.size == 1:
            _, _, rh, rk, rdk = (np.array([q]) for q in self._exact_point(float(s[0])))
        else:
            _, _, rh, rk, rdk = self.exact(s)
        dtheta = np.asarray(cs.yaw, dtype=float) - rh
        v, a, k = (np.asarray(q, dtype=float) for q in (cs.v, cs.a, cs.kappa))
        one_kd = 1.0 - rk * d
        c, sn = np.cos(dtheta), np.sin(dtheta)
        vt, vn = v * c, v * sn
        acc_t = a * c - v * v * k * sn
        acc_n = a * sn + v * v * k * c
        s_dot = vt / one_kd
        d_dot = vn
        d_ddot = acc_n - rk * s_dot * s_dot * one_kd
        s_ddot = (acc_t + s_dot * (rdk * s_dot * d + 2.0 * rk * d_dot)) / one_kd
        squeeze = np.ndim(cs.x) == 0
        if squeeze:
            s, d, s_dot, s_ddot, d_dot, d_ddot = (float(np.ravel(q)[0]) for q in (s, d, s_dot, s_ddot, d_dot, d_ddot))
        return FrenetState(s=s, s_dot=s_dot, s_ddot=s_ddot, d=d, d_dot=d_dot, d_ddot=d_ddot)

    def interpolate_per_point(self, values, s):
        """Per-input-point values (e.g. road bounds) interpolated at arc lengths s."""
        return np.interp(s, self.input_s, values)


class LineCache:
    """Reference lines of recently seen polylines, reused while the same polyline comes back.

    A planning client usually sends the same reference path for many cycles; building the line
    (spline, arc length, dense table) is then per-request-invariant work. Keys are the exact
    bytes of the float64 coordinates plus the table parameters, so a hit is the very line a cold
    build would produce. Bounded by entries and by total table samples (memory); least recently
    used entries go first. Thread-safe. `max_lines = 0` disables it.
    """

    def __init__(self, max_lines: int = 8, max_samples: int = 400_000):
        self.max_lines, self.max_samples = max_lines, max_samples
        self._lines: OrderedDict = OrderedDict()
        self._samples = 0
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    def get(self, x, y, *, step: float = 0.1, extension: float = 200.0) -> ReferenceLine:
        """The line through (x, y), from the cache when that exact polyline was seen (raises as ReferenceLine)."""
        if self.max_lines <= 0:
            return ReferenceLine(x, y, step=step, extension=extension)
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        key = (xa.shape, xa.tobytes(), ya.shape, ya.tobytes(), float(step), float(extension))
        with self._lock:
            line = self._lines.get(key)
            if line is not None:
                self._lines.move_to_end(key)
                self.hits += 1
                return line
        line = ReferenceLine(xa, ya, step=step, extension=extension)
        size = line.table_s.size
        with self._lock:
            self.misses += 1
            if key not in self._lines and size <= self.max_samples:
                self._lines[key] = line
                self._samples += size
                while len(self._lines) > self.max_lines or self._samples > self.max_samples:
                    _, old = self._lines.popitem(last=False)
                    self._samples -= old.table_s.size
        return line

    def clear(self) -> None:
        with self._lock:
            self._lines.clear()
            self._samples = 0
