"""Labelled LiDAR frames from the simulator, for training and scoring a learned detector (sketch, no training).

``python -m services.perception.dataset OUT_DIR [--scenarios ...] [--seeds ...] [--seconds S] [--every N]``
drives each (scenario, seed) with :func:`services.perception.drive.drive`, sweeps the LiDAR every
`every`-th sweep and writes one compressed ``.npz`` per run:

* ``points``  (N_total, 4) float32: x, y, z, intensity of every frame's returns, sensor frame;
* ``offsets`` (F + 1,) int64: frame f's points are ``points[offsets[f]:offsets[f + 1]]``;
* ``boxes``   (M_total, 7) float32: x, y, z, length, width, height, yaw in the body frame at the frame's
  instant (z: box centre above the ground), of every actor within `max_range`;
* ``classes`` (M_total,) int8: 0 vehicle, 1 pedestrian, 2 cyclist; ``returns`` (M_total,) int32: LiDAR
  returns on the object (0: invisible; a trainer keeps e.g. >= 3 as positives);
* ``box_offsets`` (F + 1,) int64, ``stamps`` (F,) float64, and ``mount`` (x, y, z, yaw) of the sensor.

Labels come from the world's ground truth (boxes, classes), never through the agent's channels; a split
by seed keeps evaluation frames held out. Deterministic: same scenario, seed and settings, same file.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

CLASS_ID = {"vehicle": 0, "pedestrian": 1, "cyclist": 2}
TRAINING_SCENARIOS = (
    "junction_pedestrians",
    "merge_dense_traffic",
    "pedestrian_behind_parked_car",
    "red_light_queue",
    "jaywalker",
    "cut_in",
    "slow_crossing_pedestrian",
    "long_route_mixed",
    "oncoming_left_turn",
    "unprotected_left_turn",
    "right_turn_nearby_vehicle",
    "red_light_runner",
    "static_obstacle",
    "stop_sign",
)
"""The scenarios the learned detectors train on (each scenario's seed 1, the benchmark's, is never used)."""


def frames(name: str, seed: int | None, seconds: float, every: int = 1, max_range: float = 70.0):
    """Yield (stamp, points (N, 4) float32, boxes (M, 7) float32, classes (M,), returns (M,)) per kept sweep."""
    from services.perception.drive import drive
    from services.simulator.sensors.lidar import Lidar, LidarConfig
    from services.simulator.world.buildings import statics_for

    lidar = None
    for k, run in enumerate(drive(name, seed, seconds)):
        if lidar is None:
            lidar = Lidar(LidarConfig(), statics_for(run.world.roadmap), seed=run.seed)
        scan = lidar.scan_world(run.world)  # always scanned: the noise stream does not depend on `every`
        if k % every:
            continue
        gt = run.ground_truth()
        counts = np.bincount(scan.label[scan.label >= 0], minlength=len(scan.ids))
        returns = {scan.ids[j]: int(counts[j]) for j in range(len(scan.ids))}
        ex, ey, eyaw = gt.ego.x, gt.ego.y, gt.ego.yaw
        c, s = math.cos(eyaw), math.sin(eyaw)
        rows, cls, ret = [], [], []
        for a in gt.actors:
            if a.kind not in CLASS_ID:
                continue
            bx, by = c * (a.x - ex) + s * (a.y - ey), -s * (a.x - ex) + c * (a.y - ey)
            if math.hypot(bx, by) > max_range:
                continue
            yaw = (a.yaw - eyaw + math.pi) % (2 * math.pi) - math.pi
            rows.append((bx, by, 0.5 * a.height, a.length, a.width, a.height, yaw))
            cls.append(CLASS_ID[a.kind])
            ret.append(returns.get(a.id, 0))
        yield (
            gt.stamp,
            scan.points,
            np.array(rows, dtype=np.float32).reshape(-1, 7),
            np.array(cls, dtype=np.int8),
            np.array(ret, dtype=np.int32),
        )


def write_run(path: Path, name: str, seed: int | None, seconds: float, every: int = 1) -> int:
    """Write one run's frames to `path` (.npz, compressed); the number of frames."""
    from services.simulator.sensors.lidar import LidarConfig

    stamps, pts, boxes, cls, ret = [], [], [], [], []
    for st, p, b, c, r in frames(name, seed, seconds, every):
        stamps.append(st)
        pts.append(p)
        boxes.append(b)
        cls.append(c)
        ret.append(r)
    m = LidarConfig().mount
    np.savez_compressed(
        path,
        points=np.concatenate(pts) if pts else np.zeros((0, 4), np.float32),
        offsets=np.concatenate(([0], np.cumsum([len(p) for p in pts]))).astype(np.int64),
        boxes=np.concatenate(boxes) if boxes else np.zeros((0, 7), np.float32),
        classes=np.concatenate(cls) if cls else np.zeros(0, np.int8),
        returns=np.concatenate(ret) if ret else np.zeros(0, np.int32),
        box_offsets=np.concatenate(([0], np.cumsum([len(b) for b in boxes]))).astype(np.int64),
        stamps=np.array(stamps, dtype=np.float64),
        mount=np.array([m.x, m.y, m.z, m.yaw]),
    )
    return len(stamps)


def add_training_data_args(p: argparse.ArgumentParser, scenarios: Sequence[str], seeds: Sequence[int]) -> None:
    """The trainers' data options: --data (the run-file cache), --scenarios, --seeds, --seconds, --every."""
    p.add_argument("--data", type=Path, default=Path("/tmp/paas-lidar-dataset"), help="dataset folder (cache)")
    p.add_argument("--scenarios", nargs="+", default=list(scenarios))
    p.add_argument("--seeds", type=int, nargs="+", default=list(seeds))
    p.add_argument("--seconds", type=float, default=20.0, help="sim seconds per run")
    p.add_argument("--every", type=int, default=3, help="keep every N-th sweep")


def run_files(data: Path, scenarios: Sequence[str], seeds: Sequence[int], seconds: float, every: int) -> list[Path]:
    """The run files of every (scenario, seed) in `data`, generating any missing one first."""
    data.mkdir(parents=True, exist_ok=True)
    out = []
    for name in scenarios:
        for seed in seeds:
            path = data / f"{name}-seed{seed}.npz"
            if not path.is_file():
                print(f"generating {path}", flush=True)
                write_run(path, name, seed, seconds, every)
            out.append(path)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m services.perception.dataset", description=__doc__)
    p.add_argument("out", type=Path)
    p.add_argument("--scenarios", nargs="+", default=["junction_pedestrians", "merge_dense_traffic"])
    p.add_argument("--seeds", type=int, nargs="+", default=[1])
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--every", type=int, default=5, help="keep every N-th sweep (10 Hz)")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.scenarios:
        for seed in args.seeds:
            path = args.out / f"{name}-seed{seed}.npz"
            print(f"{path}: {write_run(path, name, seed, args.seconds, args.every)} frames")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
