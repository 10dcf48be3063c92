"""The reference line's fast cold-path constructions against the plain numpy/scipy formulas they replace,
bit for bit: grid (np.linspace), sorted interval search (np.searchsorted), tridiagonal moments
(scipy solve_banded), forward differences (np.diff + append), the stacked (7, N) table and its
views (column by column), and multi-column table lookups (one take per column).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_banded

from services.planner.core.reference_line import (
    NaturalCubic,
    ReferenceLine,
    TableView,
    _forward_diff,
    _grid,
    natural_moments,
)


def same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()


def polyline(rng, n: int):
    yaw = np.cumsum(rng.normal(0.0, 0.2, n)) + rng.uniform(-3.0, 3.0)
    step = rng.uniform(0.3, 3.0, n)
    return np.cumsum(np.cos(yaw) * step) + rng.uniform(-1e4, 1e4), np.cumsum(np.sin(yaw) * step)


def reference_moments(u, y):
    """natural_moments as first written: banded matrix and scipy's solve_banded."""
    h = np.diff(u)
    n = u.size
    m = np.zeros(y.shape)
    if n > 2:
        slope = np.diff(y, axis=0) / h[:, None]
        ab = np.zeros((3, n - 2))
        ab[0, 1:] = h[1:-1]
        ab[1] = 2.0 * (h[:-1] + h[1:])
        ab[2, :-1] = h[1:-1]
        m[1:-1] = solve_banded((1, 1), ab, 6.0 * np.diff(slope, axis=0))
    return m


def test_grid_is_linspace():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        stop, n = float(rng.uniform(1e-3, 5e3)), int(rng.integers(2, 3000))
        same(_grid(stop, n), np.linspace(0.0, stop, n))


@pytest.mark.parametrize("n", [3, 4, 5, 20, 126])
def test_moments_match_solve_banded(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        u = np.cumsum(np.r_[0.0, rng.uniform(0.1, 3.0, n - 1)])
        y = rng.normal(0.0, 10.0, (n, 2))
        same(natural_moments(u, y), reference_moments(u, y))


def test_sorted_interval_search_matches_searchsorted():
    rng = np.random.default_rng(1)
    for n in (2, 3, 10, 126):
        u = np.cumsum(np.r_[0.0, rng.uniform(0.1, 3.0, n - 1)])
        sp = NaturalCubic(u, rng.normal(size=n))
        grids = [
            _grid(float(u[-1]), 2517),
            np.sort(rng.uniform(-2.0, u[-1] + 2.0, 300)),
            np.repeat(u, 2),
            u[[0, 0, -1]],
        ]
        for g in grids:
            for a, b in zip(sp.interval_sorted(g), sp.interval(g), strict=True):
                same(a, b)
            # and the plain formula (clip of searchsorted, fancy indexing)
            i = np.clip(np.searchsorted(u, g, side="right") - 1, 0, n - 2)
            same(sp.interval_sorted(g)[0], i)
            same(sp.interval_sorted(g)[1], g - u[i])


def test_stacked_spline_matches_separate_splines():
    rng = np.random.default_rng(2)
    u = np.cumsum(np.r_[0.0, rng.uniform(0.1, 3.0, 49)])
    xy = rng.normal(size=(50, 2))
    m = natural_moments(u, xy)
    both = NaturalCubic(u, xy.T.copy(), m.T)
    q = rng.uniform(-1.0, u[-1] + 1.0, (7, 11))
    for j in range(2):
        alone = NaturalCubic(u, xy[:, j].copy(), m[:, j].copy())
        for a, b in zip(both.row(j).derivatives(q), alone.derivatives(q), strict=True):
            same(a, b)
        same(both.first_derivative(q)[j], alone.first_derivative(q))


def test_forward_diff_is_diff_and_append():
    rng = np.random.default_rng(3)
    for dt in (np.float64, np.float32):
        t = rng.normal(size=(7, 501)).astype(dt)
        for a, b in zip(_forward_diff(t), t, strict=True):
            same(a, np.append(np.diff(b), b.dtype.type(0)))


@pytest.mark.parametrize("extension", [0.0, 0.05, 60.0, 200.0])
def test_table_and_views_match_column_by_column(extension):
    rng = np.random.default_rng(4)
    for n in (2, 3, 8, 126):
        x, y = polyline(rng, n)
        line = ReferenceLine(x, y, extension=extension)
        ref = TableView.of(line, 0.0, 0.0, np.float64)
        for c in range(7):
            same(line._table.cols[c], ref.cols[c])
            same(line._table.slopes[c], ref.slopes[c])
        ox, oy = float(x[0]) + 1.5, float(y[0]) - 2.5
        for dt in (np.float32, np.float64):
            view, col_view = line.view(ox, oy, dt), TableView.of(line, ox, oy, dt)
            for c in range(7):
                same(view.cols[c], col_view.cols[c])
                same(view.slopes[c], col_view.slopes[c])
            # lookups: stacked gather == one take per column
            s = rng.uniform(-extension - 3.0, line.length + extension + 3.0, (9, 13)).astype(dt)
            for cols in ((0, 1, 2, 3, 4, 5, 6), (0, 1, 3, 4, 5), (2,)):
                for a, b in zip(view.sample_frame(s, cols), col_view.sample_frame(s, cols), strict=True):
                    same(a, b)
