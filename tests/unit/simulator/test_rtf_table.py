"""`paas eval`'s real-time factor line: per scenario (mean over seeds) and the whole suite (time-weighted)."""

from __future__ import annotations

from schemas.session import Metrics
from services.simulator.evaluation import rtf_table


def _m(scenario: str, sim: float, wall: float) -> Metrics:
    return Metrics(session="s", scenario=scenario, seed=1, stamp=sim, sim_time=sim, wall_time=wall)


def test_per_scenario_mean_and_suite_ratio():
    text = rtf_table([_m("a", 10.0, 2.0), _m("a", 10.0, 5.0), _m("b", 30.0, 10.0), _m("c", 5.0, 0.0)])
    # a: mean of 5x and 2x; b: 3x; c has no wall time (not timed); suite: 50 s / 17 s
    assert text == "a 3.5x  b 3.0x  | suite 2.94x"


def test_one_scenario_has_no_suite_figure():
    assert rtf_table([_m("a", 10.0, 2.0)]) == "a 5.0x"
