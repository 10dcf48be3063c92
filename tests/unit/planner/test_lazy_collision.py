"""The lazy collision check (options.collision_check = "lazy") selects exactly what the full check selects.

Compared on the fixed request set of the equivalence test (every mode, fallbacks, hypotheses, low speed) and
on random scenes: vehicles with several hypotheses (likely and unlikely ones: the risk cost), pedestrians,
obstacles already touching the ego at t = 0 (start overlaps), scenes where nothing is free (fallback). The
reply's status, mode, trajectory and costs must be identical, bit for bit; the lazy stats count only what was
checked (collision_unchecked the feasible candidates skipped).
"""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from schemas.planner import Obstacle, PlanRequest, Polyline, Prediction
from services.planner.core.planner import Planner
from services.planner.scenarios import _pose, curved_path, straight_request, vehicle
from tests.unit.planner.equivalence_requests import requests

PX = np.arange(0.0, 151.0)
PY = np.zeros_like(PX)
SAME_STATS = ("candidates", "per_mode", "feasible", "stitched", "skipped_offsets", "lead_id", "followers")


def _lazy(req: PlanRequest) -> PlanRequest:
    return msgspec.structs.replace(req, options=msgspec.structs.replace(req.options, collision_check="lazy"))


def _hypotheses(ob: Obstacle, rng: np.random.Generator) -> Obstacle:
    """Two to four hypotheses fanning out from the obstacle's pose (some below the planner's hard threshold)."""
    k = int(rng.integers(2, 5))
    probs = rng.dirichlet(np.full(k, 0.7))
    dt = float(rng.choice([0.1, 0.2, 0.25]))
    n = int(rng.integers(8, 31))
    t = dt * np.arange(n)
    hyps = []
    for p in probs:
        yaw = ob.yaw + rng.normal(0.0, 0.6)
        v = max(ob.v + rng.normal(0.0, 2.0), 0.0)
        hyps.append(
            Prediction(
                probability=float(p),
                dt=dt,
                x=(ob.x + v * t * np.cos(yaw)).tolist(),
                y=(ob.y + v * t * np.sin(yaw)).tolist(),
                yaw=[float(yaw)] * n,
            )
        )
    return msgspec.structs.replace(ob, predictions=hyps)


def _random_scene(seed: int) -> PlanRequest:
    rng = np.random.default_rng(seed)
    v0 = float(rng.choice([0.0, 1.0, 4.0, 8.0, 12.0]))
    obstacles = []
    for i in range(int(rng.integers(0, 12))):
        kind = str(rng.choice(["vehicle", "vehicle", "pedestrian", "cyclist", "static"]))
        size = {"vehicle": (4.5, 1.8), "pedestrian": (0.6, 0.6), "cyclist": (1.8, 0.7), "static": (1.0, 1.0)}[kind]
        s, d = float(rng.uniform(-10.0, 70.0)), float(rng.uniform(-4.0, 6.0))
        v = 0.0 if kind == "static" else float(rng.uniform(0.0, 10.0))
        ob = vehicle(
            PX, PY, s, d, v, f"o{i}", kind=kind, length=size[0], width=size[1], oncoming=bool(rng.random() < 0.3)
        )
        if kind != "static" and rng.random() < 0.6:
            ob = _hypotheses(ob, rng)
        obstacles.append(ob)
    if rng.random() < 0.3:  # one obstacle already inside the ego's envelope at t = 0
        obstacles.append(
            vehicle(PX, PY, 5.0 + float(rng.uniform(-1.0, 1.0)), float(rng.choice([-2.0, 2.0])), 0.0, "touch")
        )
    if rng.random() < 0.15:  # a wall of parked cars: nothing may be free
        obstacles += [vehicle(PX, PY, 12.0, d, 0.0, f"wall{d}") for d in (-3.5, 0.0, 3.5)]
    return straight_request(v=v0, desired_speed=10.0, obstacles=obstacles, left=5.25)


def _compare(full_req: PlanRequest, planner: Planner) -> tuple[object, object]:
    full = planner.plan(full_req)
    lazy = planner.plan(_lazy(full_req))
    assert (lazy.status, lazy.mode) == (full.status, full.mode)
    assert lazy.trajectory == full.trajectory
    assert lazy.cost == full.cost
    for f in SAME_STATS:
        assert getattr(lazy.stats, f) == getattr(full.stats, f), f
    # Counts of the lazy check: only the checked candidates.
    assert full.stats.collision_unchecked == 0
    assert 0 <= lazy.stats.collision_unchecked <= lazy.stats.feasible
    assert lazy.stats.collision_free <= full.stats.collision_free
    assert lazy.stats.collision_free <= lazy.stats.feasible - lazy.stats.collision_unchecked
    for key, count in lazy.stats.rejected.items():
        assert count <= full.stats.rejected.get(key, 0), key
    for key, count in lazy.stats.start_overlaps.items():
        assert count <= full.stats.start_overlaps.get(key, 0), key
    return full, lazy


def test_the_equivalence_request_set_gets_the_same_plans():
    planner = Planner()
    for name, req in requests():
        if req.options.return_candidates:  # lazy is ignored there: every candidate is reported
            lazy = planner.plan(_lazy(req))
            assert lazy.stats.collision_unchecked == 0, name
            continue
        _compare(req, planner)


def test_random_scenes_get_the_same_plans_and_lazy_skips_work():
    planner = Planner()
    unchecked = fallbacks = overlaps = soft = 0
    for seed in range(40):
        req = _random_scene(seed)
        full, lazy = _compare(req, planner)
        unchecked += lazy.stats.collision_unchecked
        fallbacks += full.status == "fallback"
        overlaps += bool(full.stats.start_overlaps)
        soft += any(p.probability < planner.params.p_min for ob in req.obstacles for p in ob.predictions)
    # The scenes cover what the rule must get right, and the lazy check does skip candidates.
    assert fallbacks >= 2 and overlaps >= 2 and soft >= 10
    assert unchecked > 0


def test_curved_path_with_many_hypotheses():
    x, y = curved_path()
    rng = np.random.default_rng(7)
    spots = zip(rng.uniform(15.0, 90.0, 8), rng.uniform(-3.5, 3.5, 8), strict=True)
    obstacles = [_hypotheses(vehicle(x, y, float(s), float(d), 6.0, f"v{i}"), rng) for i, (s, d) in enumerate(spots)]
    ex, ey, eh = _pose(x, y, 5.0, 0.0)
    base = straight_request(v=9.0, obstacles=obstacles, left=5.25)
    req = msgspec.structs.replace(
        base,
        reference_path=Polyline(x=x.tolist(), y=y.tolist()),
        ego=msgspec.structs.replace(base.ego, x=ex, y=ey, yaw=eh),
    )
    _compare(req, Planner())


@pytest.mark.parametrize("k_risk", [0.0, 50.0, 500.0])
def test_risk_weight_does_not_change_the_selection(k_risk):
    planner = Planner(Planner().params.with_(k_risk=k_risk))
    for seed in range(60, 68):
        _compare(_random_scene(seed), planner)
