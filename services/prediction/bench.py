"""Latency benchmark of :class:`~services.prediction.predictor.Predictor` (paper Section III-D).

``bench()`` places ``vehicles`` vehicles on random dense-graph nodes (random speeds 0-15 m/s,
10 % stopped) and ``pedestrians`` walkers near them, then times ``Predictor.predict`` over
``repeats`` calls (after one warm-up) and returns the timings in ms: wall time
(``time.perf_counter``) and CPU time of this process (``time.process_time``: on a shared machine
the wall time also counts the time other processes held the cores).  Target (issue #4): median
<= 5 ms for 50 vehicles + 50 pedestrians on the 2-core reference machine.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from paas.maps import load_map
from schemas.session import Actor, EgoTruth, GroundTruth
from services.prediction.predictor import Predictor

DEFAULT_MAP = Path(__file__).resolve().parents[2] / ".." / "shared" / "maps" / "carla" / "Town01.xodr"


def make_frame(predictor: Predictor, vehicles: int, pedestrians: int, seed: int = 0) -> GroundTruth:
    """A synthetic ground-truth frame with actors on the predictor's lanes."""
    rng = np.random.default_rng(seed)
    g = predictor.graph
    actors = []
    for i, node in enumerate(rng.choice(g.n_nodes, size=vehicles, replace=False)):
        v = 0.0 if rng.random() < 0.1 else float(rng.uniform(0.5, 15.0))
        actors.append(
            Actor(id=f"v{i}", kind="vehicle", x=float(g.x[node]), y=float(g.y[node]), yaw=float(g.heading[node]), v=v)
        )
    for i, node in enumerate(rng.choice(g.n_nodes, size=pedestrians)):
        actors.append(
            Actor(
                id=f"p{i}",
                kind="pedestrian",
                x=float(g.x[node] + 3.0),
                y=float(g.y[node]),
                yaw=float(rng.uniform(-math.pi, math.pi)),
                v=float(rng.uniform(0.0, 2.0)),
                length=0.5,
                width=0.5,
            )
        )
    return GroundTruth(session="bench", tick=0, stamp=0.0, ego=EgoTruth(x=0.0, y=0.0, yaw=0.0, v=0.0), actors=actors)


def bench(
    map_path: str | Path = DEFAULT_MAP, vehicles: int = 50, pedestrians: int = 50, repeats: int = 50, **kwargs
) -> dict:
    """Time graph build and ``predict``; returns ms figures (median/p90/max) and counts."""
    road_map = load_map(map_path)
    t0 = time.perf_counter()
    predictor = Predictor(road_map, **kwargs)
    build_ms = (time.perf_counter() - t0) * 1e3
    gt = make_frame(predictor, vehicles, pedestrians)
    predictor.predict(gt)
    times, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        predictor.predict(gt)
        cpu.append((time.process_time() - c) * 1e3)
        times.append((time.perf_counter() - t) * 1e3)
    return {
        "map": str(map_path),
        "vehicles": vehicles,
        "pedestrians": pedestrians,
        "repeats": repeats,
        "nodes": predictor.graph.n_nodes,
        "edges": predictor.graph.n_edges,
        "from_cache": predictor.graph.from_cache,
        "setup_ms": build_ms,
        "median_ms": float(np.median(times)),
        "p90_ms": float(np.percentile(times, 90)),
        "max_ms": float(np.max(times)),
        "min_ms": float(np.min(times)),
        "cpu_median_ms": float(np.median(cpu)),
        "cpu_p90_ms": float(np.percentile(cpu, 90)),
        "stats": dict(predictor.stats),
    }


def format_bench(r: dict) -> str:
    """One line of :func:`bench` results."""
    return (
        f"synthetic frame ({r['vehicles']} vehicles + {r['pedestrians']} pedestrians, Town01, {r['repeats']} calls):"
        f" wall median {r['median_ms']:.2f} ms, p90 {r['p90_ms']:.2f}, min {r['min_ms']:.2f};"
        f" CPU median {r['cpu_median_ms']:.2f} ms, p90 {r['cpu_p90_ms']:.2f}"
        f" ({r['stats'].get('hypotheses', 0)} hypotheses)"
    )


if __name__ == "__main__":
    print(format_bench(bench()))
