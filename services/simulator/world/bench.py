"""Step-time benchmark of the world core: one tick with N NPC vehicles and M pedestrians.

:func:`bench_step` builds a synthetic scenario in a town (the ego on a lane, traffic spread over the
whole map), warms up, then times :meth:`World.step` (the ego braking, as with no agent answer) and,
separately, :meth:`World.ground_truth` with its msgpack encoding.  The target is a step of at most
``BUDGET_MS`` with 50 vehicles and 50 pedestrians (wall time; the process CPU time per step is
reported too, the better measure on a shared machine).  NPC lane changes are on (the default).
``python -m services.simulator.world.bench`` prints the result as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time

import msgspec
import numpy as np

from paas.maps.towns import load_town
from services.simulator.world.network import network_for
from services.simulator.world.scenario import Point, Pose, Scenario, TrafficSpec
from services.simulator.world.world import DT, World

BUDGET_MS = 2.0


def bench_scenario(town: str = "Town10HD", vehicles: int = 50, pedestrians: int = 50) -> Scenario:
    """A scenario with the ego on the town's first spawnable lane and traffic over the whole map."""
    net = network_for(load_town(town))
    lane = int(np.nonzero(net.spawnable)[0][0])
    x, y, h, _ = net.pose(lane, 5.0)
    gx, gy, _, _ = net.pose(lane, float(net.length[lane]) - 2.0)
    centre = Point(float(net.X.mean()), float(net.Y.mean()))
    return Scenario(
        name="bench",
        description="step-time benchmark",
        town=town,
        start=Pose(x, y, h),
        goal=Point(gx, gy),
        seeds=(0,),
        traffic=TrafficSpec(vehicles=vehicles, pedestrians=pedestrians, radius=1e5, around=centre),
    )


def bench_step(
    vehicles: int = 50,
    pedestrians: int = 50,
    *,
    town: str = "Town10HD",
    steps: int = 400,
    warmup: int = 40,
    seed: int = 0,
) -> dict:
    """Time ``steps`` world ticks after ``warmup`` ticks; returns the statistics as a dict (ms)."""
    t0 = time.perf_counter()
    world = World.from_scenario(bench_scenario(town, vehicles, pedestrians), seed=seed)
    build_s = time.perf_counter() - t0
    for _ in range(warmup):
        world.step(DT)
    step_ms = []
    cpu0 = time.process_time()
    for _ in range(steps):
        t = time.perf_counter()
        world.step(DT)
        step_ms.append((time.perf_counter() - t) * 1e3)
    cpu_ms = (time.process_time() - cpu0) * 1e3 / max(steps, 1)
    encoder = msgspec.msgpack.Encoder()
    gt_ms = []
    for _ in range(min(steps, 50)):
        t = time.perf_counter()
        encoder.encode(world.ground_truth("bench"))
        gt_ms.append((time.perf_counter() - t) * 1e3)
    mean = statistics.fmean(step_ms)
    return {
        "town": town,
        "vehicles": world.traffic.n,
        "pedestrians": world.peds.n,
        "steps": steps,
        "dt_s": DT,
        "step_ms_mean": round(mean, 4),
        "step_ms_p50": round(statistics.median(step_ms), 4),
        "step_ms_p95": round(float(np.percentile(step_ms, 95)), 4),
        "step_ms_max": round(max(step_ms), 4),
        # CPU time of this process per step: less disturbed than wall time when other jobs share the cores.
        "step_cpu_ms_mean": round(cpu_ms, 4),
        "lane_changes": world.traffic.lane_changes,
        "ground_truth_ms_mean": round(statistics.fmean(gt_ms), 4),
        "realtime_factor": round(DT * 1e3 / mean, 1) if mean > 0 else math.inf,
        "budget_ms": BUDGET_MS,
        "within_budget": mean <= BUDGET_MS,
        "build_s": round(build_s, 3),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def main(argv: list[str] | None = None) -> int:
    """CLI: print :func:`bench_step` as JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=50)
    ap.add_argument("--pedestrians", type=int, default=50)
    ap.add_argument("--town", default="Town10HD")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    result = bench_step(args.vehicles, args.pedestrians, town=args.town, steps=args.steps, seed=args.seed)
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
