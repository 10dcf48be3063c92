"""LiDAR sweep time: ``paas bench lidar [--json] [--sweeps N] [--actors N ...]``.

Two workloads, both with the town's roadside buildings and poles and the ground:

* **synthetic**: `actors` boxes (80 % cars, 20 % pedestrians) dropped at random (seeded) on the drivable
  lanes (>= 6 m apart along a lane) within 60 m of a fixed ego pose near a Town01 junction;
* **scenario**: real worlds (`World`) of the given scenarios, every sweep of their first seconds.

Per workload: rays per sweep, returns, actor points, and the wall time of `Lidar.scan` (median, p95,
max over `sweeps` sweeps). Target (issue 7): median <= 30 ms per ~50k-ray sweep with 50 actors.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from paas.maps.towns import load_town
from services.simulator.sensors.lidar import REFLECTIVITY, Boxes, Lidar, LidarConfig
from services.simulator.world.buildings import statics_for

TARGET_MS = 30.0


def synthetic_boxes(roadmap, x: float, y: float, n: int, radius: float, seed: int) -> Boxes:
    """`n` cars and pedestrians at random drivable-lane samples (>= 6 m apart along a lane) within `radius` of (x, y)."""
    rng = np.random.default_rng(seed)
    lanes = [l for l in roadmap.lanes.values() if l.type == "driving"]
    px = np.concatenate([l.x for l in lanes])
    py = np.concatenate([l.y for l in lanes])
    ph = np.concatenate([l.heading for l in lanes])
    d = np.hypot(px - x, py - y)
    cand = np.flatnonzero((d < radius) & (d > 6.0))[::12]  # lane samples are 0.5 m apart: one per 6 m
    pick = rng.choice(cand, size=min(n, len(cand)), replace=False)
    ped = rng.random(len(pick)) < 0.2
    return Boxes(
        x=px[pick],
        y=py[pick],
        yaw=ph[pick],
        length=np.where(ped, 0.5, 4.5),
        width=np.where(ped, 0.6, 1.9),
        height=np.where(ped, 1.8, 1.5),
        label=np.arange(len(pick)),
        reflectivity=np.where(ped, REFLECTIVITY["pedestrian"], REFLECTIVITY["vehicle"]),
    )


def _stats(times: list[float], cpu: list[float]) -> dict:
    a = np.asarray(times) * 1e3
    return {
        "median_ms": float(np.median(a)),
        "p95_ms": float(np.percentile(a, 95)),
        "max_ms": float(a.max()),
        "cpu_median_ms": float(np.median(cpu) * 1e3),
    }


def bench_synthetic(actors: int, sweeps: int, town: str = "Town01") -> dict:
    rm = load_town(town)
    lidar = Lidar(LidarConfig(), statics_for(rm), seed=0)
    # The ego on the driving-lane sample with the most lane within 60 m (a junction area: the busiest view).
    lanes = [l for l in rm.lanes.values() if l.type == "driving" and not l.in_junction]
    xs = np.concatenate([l.x for l in lanes])
    ys = np.concatenate([l.y for l in lanes])
    hs = np.concatenate([l.heading for l in lanes])
    pts = np.column_stack((xs, ys))
    k = int(np.argmax(cKDTree(pts).query_ball_point(pts[::20], 60.0, return_length=True))) * 20
    pose = (float(xs[k]), float(ys[k]), float(hs[k]))
    boxes = synthetic_boxes(rm, pose[0], pose[1], actors, 60.0, seed=1)
    times, cpu, counts, on_actors = [], [], [], []
    lidar.scan(pose, boxes)  # warm-up
    for _ in range(sweeps):
        t0, c0 = time.perf_counter(), time.process_time()
        scan = lidar.scan(pose, boxes)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        counts.append(scan.count)
        on_actors.append(int((scan.label >= 0).sum()))
    statics = len(lidar.statics.within(pose[0], pose[1], 70.0))
    return {
        "workload": f"synthetic {town}",
        "actors": boxes.n,
        "statics_in_range": statics,
        "rays": lidar.config.rays,
        "returns": int(np.mean(counts)),
        "actor_points": int(np.mean(on_actors)),
        **_stats(times, cpu),
    }


def bench_scenario(name: str, sweeps: int) -> dict:
    from services.simulator.world import World
    from services.simulator.world.scenario import SCENARIO_DIR, load_scenario

    sc = load_scenario(f"{SCENARIO_DIR}/{name}.yaml")
    world = World(sc)
    lidar = Lidar(LidarConfig(), statics_for(world.roadmap), seed=0)
    times, cpu, counts, on_actors, n_act = [], [], [], [], []
    for _ in range(sweeps):
        world.step()
        world.step()
        t0, c0 = time.perf_counter(), time.process_time()
        scan = lidar.scan_world(world)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        counts.append(scan.count)
        on_actors.append(int((scan.label >= 0).sum()))
        n_act.append(len(scan.ids))
    return {
        "workload": f"scenario {name}",
        "actors": int(np.max(n_act)),
        "statics_in_range": -1,
        "rays": lidar.config.rays,
        "returns": int(np.mean(counts)),
        "actor_points": int(np.mean(on_actors)),
        **_stats(times, cpu),
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="paas bench lidar", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument("--sweeps", type=int, default=40)
    p.add_argument("--actors", type=int, nargs="+", default=[0, 50, 100])
    p.add_argument("--scenarios", nargs="*", default=["merge_dense_traffic", "junction_pedestrians"])
    args = p.parse_args(argv)
    rows = [bench_synthetic(n, args.sweeps) for n in args.actors]
    rows += [bench_scenario(s, args.sweeps) for s in args.scenarios]
    if args.json:
        print(json.dumps({"target_median_ms": TARGET_MS, "rows": rows}, indent=2))
        return 0
    print(f"LiDAR sweep time (32 x 1600 rays, 70 m; target median <= {TARGET_MS:.0f} ms with 50 actors)")
    head = f"{'workload':<36} {'actors':>6} {'statics':>7} {'rays':>6} {'returns':>7} {'on actors':>9} {'median ms':>9} {'p95 ms':>7} {'max ms':>7} {'cpu med ms':>10}"
    print(head)
    print("-" * len(head))
    for r in rows:
        st = "" if r["statics_in_range"] < 0 else r["statics_in_range"]
        print(
            f"{r['workload']:<36} {r['actors']:>6} {st:>7} {r['rays']:>6} {r['returns']:>7} {r['actor_points']:>9}"
            f" {r['median_ms']:>9.1f} {r['p95_ms']:>7.1f} {r['max_ms']:>7.1f} {r['cpu_median_ms']:>10.1f}"
        )
    print(
        "(wall time; 'cpu med ms' = process CPU time per sweep: what a dedicated core gives when the machine is shared)"
    )
    return 0
