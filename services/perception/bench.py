"""LiDAR perception on simulator ground truth: ``paas bench perception [--json] [--scenarios ...]``.

Each scenario runs without the bus, the ego driven by the baseline lane-follower agent
(:func:`services.perception.drive.drive`). At 10 Hz (every second tick) the LiDAR (:mod:`services.simulator.sensors.lidar`, with the town's roadside
statics) sweeps the world; the sweep goes through the wire format (msgpack encode + decode) into the
perception core (:class:`~services.perception.pipeline.Perception`: classical detector + Kalman
tracker, ego pose from ground truth). Scored against the world's ground truth by
:mod:`services.perception.scoring`: ground-truth objects within the detector's range with >= 3 LiDAR
returns are the positives (fewer: don't care).

Printed: detection AP at BEV IoU 0.5 (vehicles) / 0.3 (pedestrians, cyclists) per range bin, for
cyclists also at KITTI's BEV IoU 0.5 ("ap_iou_0.5"), precision/recall at IoU and at centre distance
(2 m / 1 m / 1 m); tracking MOTA, id switches (per 100 sweeps), position, speed
and velocity RMSE, heading error of moving objects; latency per sweep of each stage (median, p95).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence

import msgspec
import numpy as np

from schemas.perception import LidarSweep
from services.perception.pipeline import Perception
from services.perception.scoring import IOU_THRESHOLD, RANGE_BINS, DetectionScore, TrackingScore, Truth, rmse

DEFAULT_SCENARIOS = ("junction_pedestrians", "merge_dense_traffic", "pedestrian_behind_parked_car", "red_light_queue")
CLASSES = ("vehicle", "pedestrian", "cyclist")
STRICT_IOU = {**IOU_THRESHOLD, "cyclist": 0.5}  # KITTI's BEV threshold for cyclists, reported beside 0.3


class DetectionScores:
    """One detector's detection scores: at IOU_THRESHOLD, and at STRICT_IOU (cyclists at IoU 0.5)."""

    def __init__(self) -> None:
        self.score = DetectionScore()
        self.strict = DetectionScore(iou=dict(STRICT_IOU))

    def add(self, detections, truths: list[Truth]) -> None:
        self.score.add(detections, truths)
        self.strict.add(detections, truths)


def truths(gt, scan, max_range: float) -> tuple[list[Truth], list[Truth]]:
    """Ground-truth objects within `max_range` of the ego: (body frame, map frame), with LiDAR point counts."""
    counts = np.bincount(scan.label[scan.label >= 0], minlength=len(scan.ids)) if len(scan.ids) else []
    pts = {scan.ids[j]: int(counts[j]) for j in range(len(scan.ids))}
    ex, ey, eyaw = gt.ego.x, gt.ego.y, gt.ego.yaw
    c, s = math.cos(eyaw), math.sin(eyaw)
    body, world = [], []
    for a in gt.actors:
        if a.kind not in ("vehicle", "pedestrian", "cyclist"):
            continue
        dx, dy = a.x - ex, a.y - ey
        bx, by = c * dx + s * dy, -s * dx + c * dy
        r = math.hypot(bx, by)
        if r > max_range:
            continue
        n = pts.get(a.id, 0)
        vx, vy = a.v * math.cos(a.yaw), a.v * math.sin(a.yaw)
        body.append(Truth(a.id, a.kind, bx, by, a.yaw - eyaw, a.length, a.width, n, r))
        world.append(Truth(a.id, a.kind, a.x, a.y, a.yaw, a.length, a.width, n, r, vx, vy))
    return body, world


def run_scenario(name: str, seed: int | None, seconds: float, det, trk, lat, detectors=None) -> int:
    """Drive `name` and score every sweep; `det`, `trk`, `lat` are one detector's accumulators, or, with
    `detectors` (a list of DetectorConfig), lists of them, one per detector, all fed the same sweeps."""
    from services.perception.drive import drive
    from services.simulator.sensors.lidar import Lidar, LidarConfig
    from services.simulator.world.buildings import statics_for

    if detectors is None:
        detectors, det, trk, lat = [None], [det], [trk], [lat]
    lidar: Lidar | None = None
    perceptions = [Perception(d) for d in detectors]
    for t in trk:
        t.new_sequence()
    sweeps = 0
    for run in drive(name, seed, seconds):
        if lidar is None:
            lidar = Lidar(LidarConfig(), statics_for(run.world.roadmap), seed=run.seed)
        gt = run.ground_truth()
        t0, c0 = time.perf_counter(), time.process_time()
        scan = lidar.scan_world(run.world)
        t1 = time.perf_counter()
        scan_cpu = time.process_time() - c0
        wire = msgspec.msgpack.encode(lidar.sweep_message(scan, session=run.session, tick=gt.tick, stamp_end=gt.stamp))
        sweep = msgspec.msgpack.decode(wire, type=LidarSweep)
        t2 = time.perf_counter()
        for perception, d, tr, la in zip(perceptions, det, trk, lat, strict=True):
            c2 = time.process_time()
            dets, tracks = perception.process(sweep, (gt.ego.x, gt.ego.y, gt.ego.yaw))
            la["perception_cpu"].append(time.process_time() - c2)
            tm = perception.timing
            la["scan_cpu"].append(scan_cpu)
            la["scan"].append(t1 - t0)
            la["wire"].append(t2 - t1)
            la["detect"].append(tm.decode + tm.detect)
            la["track"].append(tm.track)
            la["perception"].append(tm.total)
            body, world = truths(gt, scan, perception.detector.max_range)
            d.add(dets.objects, body)
            tr.add(tracks.objects, world)
        sweeps += 1
    return sweeps


def _ms(values) -> dict:
    a = np.asarray(values) * 1e3
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95))} if len(a) else {}


def evaluate(scenarios: Sequence[str], seed: int | None, seconds: float) -> dict:
    """The classical detector's report (see :func:`compare` for several detectors on the same sweeps)."""
    return compare(scenarios, seed, seconds, ("classical",))["results"]["classical"]


def compare(scenarios: Sequence[str], seed: int | None, seconds: float, kinds: Sequence[str]) -> dict:
    """One report per detector kind ("classical", "learned"), every detector fed the same sweeps."""
    from services.perception.detector import DetectorConfig

    cfgs = [DetectorConfig(kind=k) for k in kinds]
    det = [DetectionScores() for _ in kinds]
    trk = [TrackingScore() for _ in kinds]
    keys = ("scan", "scan_cpu", "wire", "detect", "track", "perception", "perception_cpu")
    lat: list[dict[str, list[float]]] = [{k: [] for k in keys} for _ in kinds]
    sweeps = {name: run_scenario(name, seed, seconds, det, trk, lat, cfgs) for name in scenarios}
    return {
        "scenarios": sweeps,
        "results": {
            k: _report(sweeps, c.name, d, t, la) for k, c, d, t, la in zip(kinds, cfgs, det, trk, lat, strict=True)
        },
    }


def _report(sweeps: dict, detector: str, both: DetectionScores, trk: TrackingScore, lat: dict) -> dict:
    detection = {}
    det = both.score
    for kind in CLASSES:
        p, r = det.precision_recall(kind)
        cp, cr = det.centre_precision_recall(kind)
        bins = {
            f"{lo:.0f}-{'inf' if math.isinf(hi) else f'{hi:.0f}'}m": {
                "positives": det.count(kind, lo, hi),
                "ap": det.ap(kind, lo, hi),
                "precision": det.precision_recall(kind, lo, hi)[0],
                "recall": det.precision_recall(kind, lo, hi)[1],
            }
            for lo, hi in RANGE_BINS
        }
        detection[kind] = {
            "positives": det.count(kind),
            "ap": det.ap(kind),
            "precision": p,
            "recall": r,
            "centre_precision": cp,
            "centre_recall": cr,
            "bins": bins,
        }
        if STRICT_IOU[kind] != IOU_THRESHOLD[kind]:
            detection[kind]["ap_iou_0.5"] = both.strict.ap(kind)
            for (lo, hi), b in zip(RANGE_BINS, bins.values(), strict=True):
                b["ap_iou_0.5"] = both.strict.ap(kind, lo, hi)
    tracking = {
        "frames": trk.frames,
        "gt": trk.gt,
        "mota": trk.mota,
        "fn": trk.fn,
        "fp": trk.fp,
        "id_switches": trk.idsw,
        "id_switches_per_100_frames": 100.0 * trk.idsw / max(trk.frames, 1),
        "position_rmse_m": rmse(trk.pos_err),
        "speed_rmse_vehicle_mps": rmse(trk.speed_err.get("vehicle", [])),
        "speed_rmse_pedestrian_mps": rmse(trk.speed_err.get("pedestrian", [])),
        "velocity_rmse_mps": rmse(trk.vel_err),
        "heading_mae_moving_rad": float(np.mean(trk.yaw_err)) if trk.yaw_err else float("nan"),
    }
    return {
        "scenarios": sweeps,
        "detector": detector,
        "detection": detection,
        "tracking": tracking,
        "latency": {k: _ms(v) for k, v in lat.items()},
    }


def format_comparison(res: dict) -> str:
    """Side by side: AP per class and range bin, MOTA, median latency of each detector."""
    kinds = list(res["results"])
    head = f"{'class':<11} {'range':<9} {'pos':>5} " + " ".join(f"{'AP ' + k:>15}" for k in kinds)
    out = [
        f"sweeps per scenario: {res['scenarios']}",
        "",
        "Detectors side by side (same sweeps)",
        head,
        "-" * len(head),
    ]
    first = res["results"][kinds[0]]["detection"]
    for cls, d in first.items():
        aps = " ".join(f"{res['results'][k]['detection'][cls]['ap']:>15.3f}" for k in kinds)
        out.append(f"{cls:<11} {'all':<9} {d['positives']:>5} {aps}")
        for b, v in d["bins"].items():
            aps = " ".join(f"{res['results'][k]['detection'][cls]['bins'][b]['ap']:>15.3f}" for k in kinds)
            out.append(f"{'':<11} {b:<9} {v['positives']:>5} {aps}")
    for label, key, fmt in (("MOTA", "mota", ".3f"), ("id sw /100", "id_switches_per_100_frames", ".2f")):
        vals = " ".join(f"{res['results'][k]['tracking'][key]:>15{fmt}}" for k in kinds)
        out.append(f"{label:<27} {vals}")
    for label, key in (("detect median ms", "detect"), ("percep. median ms", "perception")):
        vals = " ".join(f"{res['results'][k]['latency'][key].get('median_ms', float('nan')):>15.1f}" for k in kinds)
        out.append(f"{label:<27} {vals}")
    out.append("(AP at BEV IoU 0.5 vehicles, 0.3 pedestrians and cyclists; latency: wall time per sweep here)")
    for k in kinds:
        out += ["", f"=== {k} ===", format_report(res["results"][k])]
    return "\n".join(out)


def format_report(res: dict) -> str:
    out = [
        f"sweeps per scenario: {res['scenarios']}",
        "",
        f"Detection ({res['detector']}; body frame; positives: >= 3 returns)",
    ]
    head = f"{'class':<11} {'range':<9} {'pos':>5} {'AP':>6} {'P@IoU':>6} {'R@IoU':>6} {'P@ctr':>6} {'R@ctr':>6}"
    out += [head, "-" * len(head)]
    for kind, d in res["detection"].items():
        out.append(
            f"{kind:<11} {'all':<9} {d['positives']:>5} {d['ap']:>6.3f} {d['precision']:>6.3f} {d['recall']:>6.3f}"
            f" {d['centre_precision']:>6.3f} {d['centre_recall']:>6.3f}"
        )
        for b, v in d["bins"].items():
            pr = f" {v['precision']:>6.3f} {v['recall']:>6.3f}" if "precision" in v else ""
            out.append(f"{'':<11} {b:<9} {v['positives']:>5} {v['ap']:>6.3f}{pr}")
        if "ap_iou_0.5" in d:
            bins05 = "  ".join(f"{b} {v['ap_iou_0.5']:.3f}" for b, v in d["bins"].items())
            out.append(f"{'':<11} AP at IoU 0.5: {d['ap_iou_0.5']:.3f}  ({bins05})")
    out.append("(AP / P / R at BEV IoU 0.5 vehicles, 0.3 pedestrians and cyclists; 'ctr': centre within 2 m / 1 m)")
    t = res["tracking"]
    out += [
        "",
        "Tracking (confirmed tracks vs positives, map frame)",
        f"MOTA {t['mota']:.3f}  GT {t['gt']}  FN {t['fn']}  FP {t['fp']}  id switches {t['id_switches']}"
        f" ({t['id_switches_per_100_frames']:.2f} per 100 sweeps)",
        f"position RMSE {t['position_rmse_m']:.3f} m  speed RMSE vehicles {t['speed_rmse_vehicle_mps']:.3f} m/s,"
        f" pedestrians {t['speed_rmse_pedestrian_mps']:.3f} m/s  velocity RMSE {t['velocity_rmse_mps']:.3f} m/s"
        f"  heading MAE (moving) {t['heading_mae_moving_rad']:.3f} rad",
        "",
        "Latency per sweep (this machine)",
    ]
    for k, v in res["latency"].items():
        if v:
            out.append(f"{k:<14} median {v['median_ms']:6.1f} ms  p95 {v['p95_ms']:6.1f} ms")
    out.append(
        "(wall time; perception = decode + detect + track, perception_cpu / scan_cpu: process CPU time;"
        " scan = the simulator's LiDAR; wire = msgpack encode + decode)"
    )
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="paas bench perception", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of the tables")
    p.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS))
    p.add_argument("--seed", type=int, default=None, help="seed of every scenario (default: its first)")
    p.add_argument("--seconds", type=float, default=20.0, help="sim seconds per scenario")
    p.add_argument(
        "--detector", choices=("all", "refined", "learned", "classical"), default="all", help="detector(s) to score"
    )
    args = p.parse_args(argv)
    kinds = ("classical", "refined", "learned") if args.detector == "all" else (args.detector,)
    res = compare(args.scenarios, args.seed, args.seconds, kinds)
    if args.json:
        print(json.dumps(res, indent=2))
    elif len(kinds) == 1:
        print(format_report(res["results"][kinds[0]]))
    else:
        print(format_comparison(res))
    return 0
