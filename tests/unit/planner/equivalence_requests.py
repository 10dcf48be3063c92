"""A fixed, deterministic set of planning requests covering every mode and code path of the core.

Used by test_equivalence.py: the replies of the optimised planner must match the recorded replies
of the pre-optimisation planner (tests/unit/planner/data/golden_replies.json). The requests do not
depend on planner output (no rollouts), so the set stays the same whatever the planner does.

Regenerate the golden file (only when a behaviour change is intended) with
`python -m tests.unit.planner.equivalence_requests`.
"""

from __future__ import annotations

import json
import pathlib

import msgspec
import numpy as np

from schemas.planner import PlanOptions, PlanRequest, Prediction, RoadBounds, TargetLane, Trajectory
from services.planner.scenarios import curved_path, standard_request, straight_request, vehicle
from tests.support.plan_requests import light_request, valid_request

GOLDEN = pathlib.Path(__file__).with_name("data") / "golden_replies.json"
PX = np.arange(0.0, 151.0)
PY = np.zeros_like(PX)


def _wire(d: dict) -> PlanRequest:
    return msgspec.msgpack.decode(msgspec.msgpack.encode(d), type=PlanRequest)


def _previous(v: float, x0: float = 5.0, stamp: float = 0.0) -> Trajectory:
    """A straight constant-speed previous plan along +x (for stitching)."""
    t = 0.1 * np.arange(51)
    return Trajectory(
        t=t.tolist(),
        x=(x0 + v * t).tolist(),
        y=[0.0] * 51,
        yaw=[0.0] * 51,
        v=[v] * 51,
        a=[0.0] * 51,
        kappa=[0.0] * 51,
        stamp=stamp,
    )


def requests() -> list[tuple[str, PlanRequest]]:
    """(name, request) pairs; a few ask for every candidate (their costs are compared too)."""
    out: list[tuple[str, PlanRequest]] = []
    for n in (0, 10, 50):
        out.append((f"standard_{n}", standard_request(n)))
    out.append(("dense_10", standard_request(10, lateral=11, horizons=10, speeds=13)))
    std = standard_request(10)
    out.append(
        (
            "standard_10_candidates",
            msgspec.structs.replace(std, options=msgspec.structs.replace(std.options, return_candidates=True)),
        )
    )
    out.append(("standard_10_cautious", msgspec.structs.replace(std, style=0.0)))
    out.append(("standard_10_sporty", msgspec.structs.replace(std, style=1.0)))
    x, _ = curved_path()
    road = RoadBounds(left=[5.25] * len(x), right=[-2.5 - 0.01 * i for i in range(len(x))])
    out.append(("standard_10_road_arrays", msgspec.structs.replace(std, road=road)))
    out.append(("standstill", straight_request(v=0.0, desired_speed=10.0)))
    out.append(("low_speed", straight_request(v=1.2, desired_speed=8.0)))
    out.append(
        (
            "low_speed_offset",
            msgspec.structs.replace(
                straight_request(v=1.0, desired_speed=8.0),
                ego=msgspec.structs.replace(straight_request(v=1.0).ego, y=0.6, yaw=0.05),
            ),
        )
    )
    out.append(("red_light", straight_request(v=10.0, stops=[(40.0, 0.0, "red_light")])))
    out.append(("red_light_close", straight_request(v=6.0, stops=[(14.0, 0.0, "red_light")])))
    out.append(("yellow_far", straight_request(v=10.0, stops=[(37.25, 0.0, "yellow_light")])))
    out.append(("yellow_near", straight_request(v=10.0, stops=[(15.25, 0.0, "yellow_light")])))
    out.append(("goal", straight_request(v=5.0, stops=[(60.0, 0.3, "goal")])))
    lead = vehicle(PX, PY, 35.0, 0.0, 6.0, "lead")
    out.append(("lead", straight_request(v=10.0, obstacles=[lead], left=1.75)))
    out.append(("lead_close", straight_request(v=10.0, obstacles=[vehicle(PX, PY, 20.0, 0.0, 6.0, "lead")], left=1.75)))
    parked = vehicle(PX, PY, 40.0, 0.0, 0.0, "parked")
    out.append(("parked", straight_request(v=8.0, obstacles=[parked], left=5.25)))
    stream = [vehicle(PX, PY, 5.0 + 9.0 * i, 3.5, 6.0, f"stream{i}") for i in range(-6, 10)]
    out.append(("parked_stream", straight_request(v=6.0, obstacles=[parked, *stream], left=5.25)))
    blockers = [vehicle(PX, PY, 13.0, d, 0.0, f"block{d}") for d in (0.0, 3.5)]
    out.append(("boxed_in", straight_request(v=10.0, obstacles=blockers, left=5.25)))
    out.append(("wall", straight_request(v=12.0, obstacles=[vehicle(PX, PY, 19.5, 0.0, 0.0, "wall")], left=1.75)))
    ob = vehicle(PX, PY, 30.0, -3.0, 0.0, "maybe")
    stay = Prediction(probability=0.95, dt=0.5, x=[ob.x] * 11, y=[ob.y] * 11, yaw=[0.0] * 11)
    pull = Prediction(
        probability=0.05,
        dt=0.5,
        x=[ob.x + 0.5 * i for i in range(11)],
        y=[min(-3.0 + 0.6 * i, 0.0) for i in range(11)],
        yaw=[0.3] * 11,
    )
    soft = msgspec.structs.replace(ob, predictions=[stay, pull])
    out.append(("unlikely_hypothesis", straight_request(v=8.0, obstacles=[soft], left=1.75)))
    hard = msgspec.structs.replace(
        ob, predictions=[msgspec.structs.replace(stay, probability=0.5), msgspec.structs.replace(pull, probability=0.5)]
    )
    out.append(("likely_hypothesis", straight_request(v=8.0, obstacles=[hard], left=1.75)))
    ped = vehicle(PX, PY, 30.0, -2.5, 1.4, "ped", kind="pedestrian", length=0.6, width=0.6)
    ped = msgspec.structs.replace(ped, yaw=np.pi / 2)
    cyc = vehicle(PX, PY, 45.0, 1.0, 4.0, "cyc", kind="cyclist", length=1.8, width=0.7)
    static = vehicle(PX, PY, 70.0, 2.0, 0.0, "box", kind="static", length=1.0, width=1.0)
    out.append(("mixed_kinds", straight_request(v=8.0, obstacles=[ped, cyc, static], left=5.25)))
    out.append(("merge_free", straight_request(v=8.0, left=5.25, target_lane=TargetLane(d=3.5, width=3.5))))
    pv = vehicle(PX, PY, 30.0, 3.5, 8.0, "pv")
    fv = vehicle(PX, PY, 0.0, 3.5, 8.0, "fv")
    out.append(
        ("merge_gap", straight_request(v=8.0, left=5.25, obstacles=[pv, fv], target_lane=TargetLane(d=3.5, width=3.5)))
    )
    out.append(
        ("merge_pv_only", straight_request(v=8.0, left=5.25, obstacles=[pv], target_lane=TargetLane(d=3.5, width=3.5)))
    )
    out.append(
        ("merge_fv_only", straight_request(v=8.0, left=5.25, obstacles=[fv], target_lane=TargetLane(d=3.5, width=3.5)))
    )
    follower = vehicle(PX, PY, 0.0, 0.0, 12.0, "follower")
    out.append(("follower", straight_request(v=3.0, obstacles=[follower])))
    base = straight_request(v=8.0)
    out.append(
        (
            "stitched",
            msgspec.structs.replace(
                base, stamp=0.1, ego=msgspec.structs.replace(base.ego, x=5.85), previous_trajectory=_previous(8.0)
            ),
        )
    )
    out.append(
        (
            "not_stitched",
            msgspec.structs.replace(
                base, stamp=0.1, ego=msgspec.structs.replace(base.ego, x=8.0), previous_trajectory=_previous(8.0)
            ),
        )
    )
    opts = PlanOptions(
        dt=0.2,
        horizon=6.0,
        horizons=[3.0, 4.5, 6.0],
        lateral_offsets=[-1.0, 0.0, 1.0, 2.0],
        speed_offsets=[-2.0, 0.0, 2.0],
        return_candidates=True,
    )
    out.append(("coarse_grid_candidates", straight_request(v=8.0, obstacles=[lead], options=opts)))
    t = np.linspace(0.0, np.pi, 120)
    bend = PlanRequest(
        request_id="bend",
        stamp=0.0,
        ego=straight_request().ego.__class__(x=30.0, y=0.0, yaw=np.pi / 2, v=7.0),
        reference_path=straight_request().reference_path.__class__(
            x=(30.0 * np.cos(t)).tolist(), y=(30.0 * np.sin(t)).tolist()
        ),
        road=RoadBounds(left=3.5, right=-3.5),
        desired_speed=12.0,
    )
    out.append(("semicircle", bend))
    out.append(("wire_valid", _wire(valid_request("w1"))))
    out.append(("wire_light", _wire(light_request("w2"))))
    return out


def summarise(reply, with_candidates: bool) -> dict:
    """The parts of a reply the equivalence test compares (everything but timings)."""
    tr = reply.trajectory
    st = reply.stats
    out = {
        "status": reply.status,
        "mode": reply.mode,
        "cost": dict(reply.cost),
        "trajectory": {k: list(getattr(tr, k)) for k in ("t", "x", "y", "yaw", "v", "a", "kappa")},
        "stitched": bool(tr.stitched),
        "stats": {
            "candidates": st.candidates,
            "per_mode": dict(st.per_mode),
            "feasible": st.feasible,
            "collision_free": st.collision_free,
            "rejected": dict(st.rejected),
            "skipped_offsets": st.skipped_offsets,
            "lead_id": st.lead_id,
            "followers": list(st.followers),
            "active_stop": st.active_stop,
        },
    }
    if with_candidates and reply.candidates:
        out["candidates"] = [
            {
                "mode": c.mode,
                "T": c.T,
                "d": c.d,
                "cost": c.cost,
                "feasible": c.feasible,
                "reason": c.reason,
                "x_end": c.x[-1],
                "y_end": c.y[-1],
                "v_end": c.v[-1],
            }
            for c in reply.candidates
        ]
    return out


def main() -> None:
    from services.planner.core.planner import Planner

    planner = Planner()
    data = {name: summarise(planner.plan(req), req.options.return_candidates) for name, req in requests()}
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(data, separators=(",", ":")))
    print(f"wrote {len(data)} replies to {GOLDEN}")


if __name__ == "__main__":
    main()
