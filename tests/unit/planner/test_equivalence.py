"""The optimised planner core gives the same answers as the pre-optimisation core.

tests/unit/planner/data/golden_replies.json holds the replies of the planner before the speed work
of issue #2 (reference-line cache, float32 layout, cheaper collision stages) to the fixed request
set of equivalence_requests.py: every mode, fallbacks, stitching, low speed, hypotheses, road
arrays, several styles. Status, mode, every count in the stats (candidates, feasible,
collision-free, rejections per reason and per obstacle) must match exactly; costs and the chosen
trajectory to float32 round-off (the hot path has always been float32 about the start position).
Behaviour added since (the lateral margin to moving vehicles) is switched off here: this test is
about the optimisations, the behaviour tests cover the rest.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from services.planner.core.params import PlannerParams
from services.planner.core.planner import Planner
from tests.unit.planner.equivalence_requests import GOLDEN, requests, summarise

GOLD = json.loads(GOLDEN.read_text())
CASES = requests()
TRAJ_TOL = {"t": 1e-12, "x": 2e-4, "y": 2e-4, "yaw": 1e-4, "v": 1e-4, "a": 1e-3, "kappa": 1e-4}


def test_the_request_set_is_the_recorded_one():
    assert [name for name, _ in CASES] == list(GOLD)


@pytest.mark.parametrize("cached", [False, True], ids=["cold", "warm"])
def test_replies_match_the_recorded_replies(cached):
    planner = Planner(PlannerParams(vehicle_margin=0.0))
    for name, req in CASES:
        if cached:
            planner.plan(req)  # second call reuses the cached reference line
        got = summarise(planner.plan(req), req.options.return_candidates)
        want = GOLD[name]
        assert (got["status"], got["mode"], got["stitched"]) == (want["status"], want["mode"], want["stitched"]), name
        assert got["stats"] == want["stats"], name
        assert got["cost"].keys() == want["cost"].keys(), name
        for k, v in want["cost"].items():
            assert got["cost"][k] == pytest.approx(v, rel=1e-5, abs=1e-6), f"{name}: cost {k}"
        for k, tol in TRAJ_TOL.items():
            np.testing.assert_allclose(got["trajectory"][k], want["trajectory"][k], rtol=0, atol=tol, err_msg=name)
        if "candidates" in want:
            gc, wc = got["candidates"], want["candidates"]
            assert [(c["mode"], c["feasible"], c["reason"]) for c in gc] == [
                (c["mode"], c["feasible"], c["reason"]) for c in wc
            ], name
            for key, tol in (("T", 1e-12), ("d", 1e-12), ("x_end", 2e-4), ("y_end", 2e-4), ("v_end", 1e-4)):
                np.testing.assert_allclose([c[key] for c in gc], [c[key] for c in wc], rtol=0, atol=tol, err_msg=name)
            np.testing.assert_allclose([c["cost"] for c in gc], [c["cost"] for c in wc], rtol=1e-5, atol=1e-6)
