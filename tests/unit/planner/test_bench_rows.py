"""`paas bench planner`'s planning-cycle rows (services/planner/bench.py), run for a few cycles."""

from __future__ import annotations

import io
import time

from services.planner import bench


def test_every_row_plans_and_the_idle_row_sleeps_outside_the_timing():
    t0 = time.perf_counter()
    rows = bench.bench_core(cycles=3, warmup=1)
    wall = time.perf_counter() - t0
    assert [r["scene"] for r in rows] == [name for name, *_ in bench.ROWS]
    idle = next(r for r in rows if r["scene"].endswith("idle"))
    assert idle["idle_before_ms"] == bench.IDLE_S * 1e3
    assert all(r["idle_before_ms"] == 0.0 for r in rows if r is not idle)
    assert wall >= 3 * bench.IDLE_S, "the idle row slept before each cycle"
    assert idle["min_ms"] < bench.IDLE_S * 1e3  # the sleep is not timed as planning (a plan takes ~5 ms)
    assert all(r["status"] == "ok" and r["candidates"] > 0 for r in rows)
    out = io.StringIO()
    bench.print_core({"core": rows}, out)
    assert "standard, 10 obstacles, idle" in out.getvalue()
