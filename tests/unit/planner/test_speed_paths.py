"""The speed paths of the planner core: the reference-line cache and the factored candidate conversion."""

from __future__ import annotations

import numpy as np
import pytest

from services.planner.core.candidates import combine
from services.planner.core.reference_line import FrenetState, LineCache, ReferenceLine, ReferencePathError
from services.planner.scenarios import curved_path


def test_line_cache_reuses_only_the_identical_polyline():
    x, y = curved_path()
    cache = LineCache(max_lines=2)
    a = cache.get(x.tolist(), y.tolist(), extension=150.0)
    assert cache.get(list(x), list(y), extension=150.0) is a  # same values, other container: a hit
    assert (cache.hits, cache.misses) == (1, 1)
    y2 = y.copy()
    y2[60] += 1e-9  # one coordinate differs in the last bits: a different line
    b = cache.get(x, y2, extension=150.0)
    assert b is not a and cache.misses == 2
    assert cache.get(x, y, extension=60.0) is not a, "table parameters are part of the key"
    # Bounded: the least recently used line went first.
    assert cache.get(x, y2, extension=150.0) is b
    assert cache.get(x, y, extension=150.0) is not a
    # A hit is exactly the line a cold build gives.
    cold = ReferenceLine(x, y, extension=150.0)
    hot = cache.get(x, y, extension=150.0)
    for name in ("table_s", "table_x", "table_y", "table_heading", "table_kappa", "table_dkappa"):
        np.testing.assert_array_equal(getattr(hot, name), getattr(cold, name))


def test_line_cache_bounds_memory_and_can_be_disabled():
    x, y = curved_path()
    cache = LineCache(max_lines=8, max_samples=100)  # smaller than one table: never stored
    assert cache.get(x, y) is not cache.get(x, y)
    off = LineCache(max_lines=0)
    assert off.get(x, y) is not off.get(x, y)
    with pytest.raises(ReferencePathError):
        LineCache().get([0.0, 0.0], [1.0, 1.0])


def test_factored_candidates_equal_the_per_candidate_conversion():
    """combine() (per-profile terms once, gathered per candidate) equals ReferenceLine.to_cartesian bit for bit."""
    x, y = curved_path()
    line = ReferenceLine(x, y, extension=150.0)
    view = line.view(float(x[20]), float(y[20]))
    rng = np.random.default_rng(5)
    P, Q, N, K = 12, 7, 60, 31
    f32 = np.float32
    t = np.linspace(0.0, 5.0, K)
    s = (20.0 + rng.uniform(0, 12, (P, 1)) * t + rng.uniform(-0.5, 0.5, (P, 1)) * t**2).astype(f32)
    sd = (rng.uniform(0, 12, (P, 1)) + rng.uniform(-1, 1, (P, 1)) * t).astype(f32)
    sdd = rng.uniform(-2, 2, (P, K)).astype(f32)
    d = (rng.uniform(-3, 3, (Q, 1)) * np.tanh(t)).astype(f32)
    dd = rng.uniform(-1, 1, (Q, K)).astype(f32)
    ddd = rng.uniform(-1, 1, (Q, K)).astype(f32)
    sd[0] = 0.0  # a standing profile exercises the standstill branch
    dd[0] = 0.0
    cl, cq = rng.integers(0, P, N), rng.integers(0, Q, N)
    cands = combine(view.sample_frame(s), sd, sdd, d, dd, ddd, cl, cq)
    fs = FrenetState(s=s[cl], s_dot=sd[cl], s_ddot=sdd[cl], d=d[cq], d_dot=dd[cq], d_ddot=ddd[cq])
    ref = line.to_cartesian(fs, ref=view.sample_frame(s[cl]))
    for name in ("x", "y", "v", "a", "kappa", "cos_rel", "sin_rel"):
        np.testing.assert_array_equal(getattr(cands, name), getattr(ref, name), err_msg=name)
    rows = np.arange(N)
    np.testing.assert_array_equal(cands.heading(rows), ref.yaw)
    assert not cands.moving.all() and cands.moving.any()
