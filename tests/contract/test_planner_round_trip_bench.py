"""`paas bench planner`'s round trip: real router, planner replica and floor server processes per placement."""

from __future__ import annotations

import io

import pytest

from paas import placement
from services.planner.bench import PLACEMENTS, bench_round_trip, print_table


@pytest.mark.timeout(180)
def test_round_trip_and_its_zenoh_floor_are_measured_side_by_side_for_every_placement():
    before = placement.allowed_cpus()
    runs = bench_round_trip(12, block=4, placements=PLACEMENTS)
    assert placement.allowed_cpus() == before, "the client's threads are back on every CPU after its blocks"
    assert [rt["placement"] for rt in runs] == list(PLACEMENTS)
    assert [rt["cpus"] for rt in runs] == ["", str(min(before)), str(min(before))]
    for rt in runs:
        assert rt["queries"] == 12
        assert rt["request_bytes"] > 1000 and rt["reply_bytes"] > 1000
        # the planner computes: the round trip is longer than its compute, the overhead positive
        assert rt["round_trip_p50_ms"] > rt["compute_p50_ms"] > 0.5
        assert 0.0 < rt["overhead_p10_ms"] <= rt["overhead_p50_ms"] <= rt["overhead_p99_ms"]
        # the floor waited as long as the planner computed (its warm-up median) and answered through the router
        assert rt["floor_wait_ms"] > 0.5
        assert 0.0 < rt["floor_overhead_p10_ms"] <= rt["floor_overhead_p50_ms"] <= rt["floor_overhead_p99_ms"]
        assert rt["floor_overhead_p50_ms"] < 50.0
    buf = io.StringIO()
    print_table({"cpu": "test", "cores": 2, "round_trip": runs}, out=buf)
    out = buf.getvalue()
    assert "floor p50" in out and "planner share" in out
    assert "free (the scheduler's)" in out and f"router + planner on CPU {min(before)}" in out


@pytest.mark.timeout(60)
def test_round_trip_without_the_floor():
    (rt,) = bench_round_trip(3, floor=False)
    assert rt["queries"] == 3 and rt["placement"] == "free" and "floor_overhead_p50_ms" not in rt


def test_an_unknown_placement_is_refused():
    with pytest.raises(ValueError, match="placement 'everywhere'"):
        bench_round_trip(1, placements=("everywhere",))
