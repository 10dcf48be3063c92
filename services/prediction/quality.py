"""Prediction quality on simulator ground truth: ``paas bench prediction [--json] [--scenarios ...]``.

Each scenario runs without the bus (:class:`~services.simulator.run.SimRun`) with the ego simply
following its default command (``advance(None)``).  Every ``every`` seconds of sim time (from 1 s
on) all actors are predicted by :class:`~services.prediction.predictor.Predictor` (the call is
timed: latency per frame, vehicles and pedestrians) and every vehicle also by a constant-velocity
baseline (``x + v cos(yaw) t``).  The ground truth of each vehicle id is kept over the next
``horizon`` seconds; ids that disappear (despawn, respawn under a new ``#`` serial) or jump are
skipped.  Per prediction (see :func:`score`):

* ADE/FDE at 3 s and 5 s of the most likely hypothesis, minADE/minFDE over all hypotheses;
* miss: minFDE@3 s > 2 m;
* Brier score and NLL of the hypothesis closest to the truth at 3 s (one-hot target: the
  hypothesis with the smallest FDE@3 s "came true"; probabilities renormalised to sum 1).  The
  single-hypothesis CV baseline always scores Brier 0 / NLL 0: those columns only rank
  multi-hypothesis calibration.

Samples are "junction" when the vehicle is on or within ``junction_radius`` m of a junction lane
centreline at any time of the prediction window (now + horizon), else "straight"; "moving" is the
subset with v >= 0.5 m/s at prediction time; "lane_change" the samples whose vehicle is, 3 s later,
on a lane laterally adjacent (dense graph ``lane_left`` / ``lane_right``) to the lanes of its
keep-lane paths (it changed lanes).  For the lane-change hypotheses
(:mod:`~services.prediction.lane_change`) the report also gives the Brier score and NLL of the
binary event "the lane-change hypothesis came true" (it had the smallest FDE@3 s) over the samples
that were offered one; ``--fit-lane-change`` refits the logistic rule (every vehicle next to a
same-direction lane gets a candidate) and prints its coefficients and scores.  Targets (issue): junction minFDE@3 s <= 1.5 m and
<= half the CV FDE@3 s; miss rate <= 10 %.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from paas.maps import DRIVABLE_LANE_TYPES, RoadMap
from schemas.planner import Prediction
from schemas.session import GroundTruth
from services.prediction.predictor import Predictor

DEFAULT_SCENARIOS = (
    "red_light_queue",
    "unprotected_left_turn",
    "right_turn_nearby_vehicle",
    "long_route_mixed",
    "merge_dense_traffic",
)
HORIZONS = (3.0, 5.0)
MISS_THRESHOLD = 2.0
"""A prediction misses when its minFDE@3 s exceeds this, m."""
MOVING_SPEED = 0.5
"""Vehicles at least this fast at prediction time count as "moving", m/s."""
MAX_JUMP = 5.0
"""A ground-truth step longer than this within one tick is a teleport: the sample is skipped, m."""
METRICS = ("ade3", "fde3", "min_ade3", "min_fde3", "ade5", "fde5", "min_ade5", "min_fde5", "miss", "brier", "nll")
SPLITS = ("straight", "junction", "moving", "lane_change", "all")
MODELS = ("ours", "cv")
TARGETS = {
    "junction_min_fde3_m": 1.5,
    "junction_min_fde3_vs_cv_fde3": 0.5,
    "miss_rate": 0.10,
}

# --- metric functions --------------------------------------------------------------------------


def _xy(h: Prediction | np.ndarray) -> np.ndarray:
    if isinstance(h, Prediction):
        return np.column_stack([np.asarray(h.x, float), np.asarray(h.y, float)])
    return np.asarray(h, float)


def displacement(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Euclidean error per sample of two (N, 2) trajectories (truncated to the shorter)."""
    n = min(len(pred), len(truth))
    return np.hypot(pred[:n, 0] - truth[:n, 0], pred[:n, 1] - truth[:n, 1])


def ade_fde(pred: np.ndarray, truth: np.ndarray, k: int) -> tuple[float, float]:
    """ADE (mean over samples 1..k, sample 0 = now) and FDE (error at sample k)."""
    err = displacement(pred[: k + 1], truth[: k + 1])
    if len(err) < k + 1 or k < 1:
        raise ValueError(f"need {k + 1} samples, got prediction {len(pred)} / truth {len(truth)}")
    return float(err[1:].mean()), float(err[k])


def brier_nll(probabilities: Sequence[float], came_true: int) -> tuple[float, float]:
    """Brier score (sum of squared errors vs the one-hot target) and -log p of the true hypothesis."""
    p = np.clip(np.asarray(probabilities, float), 0.0, None)
    total = p.sum()
    p = p / total if total > 0 else np.full(len(p), 1.0 / len(p))
    target = np.zeros(len(p))
    target[came_true] = 1.0
    return float(((p - target) ** 2).sum()), float(-math.log(max(p[came_true], 1e-6)))


def score(
    hypotheses: Sequence[tuple[float, np.ndarray]] | Sequence[Prediction],
    truth: np.ndarray,
    dt: float,
    horizons: tuple[float, float] = HORIZONS,
    miss_threshold: float = MISS_THRESHOLD,
) -> dict[str, float]:
    """All metrics of one prediction: ``hypotheses`` as Predictions or (probability, (N, 2) xy) pairs.

    ``truth`` is (N, 2) at the same sample times (sample 0 = now, every ``dt``).
    """
    if not hypotheses:
        raise ValueError("no hypotheses")
    hyps = [(h.probability, _xy(h)) if isinstance(h, Prediction) else (float(h[0]), _xy(h[1])) for h in hypotheses]
    probs = [p for p, _ in hyps]
    best = int(np.argmax(probs))
    truth = np.asarray(truth, float)
    out: dict[str, float] = {}
    for horizon, tag in zip(horizons, ("3", "5"), strict=True):
        k = round(horizon / dt)
        per = [ade_fde(xy, truth, k) for _, xy in hyps]
        out[f"ade{tag}"], out[f"fde{tag}"] = per[best]
        out[f"min_ade{tag}"] = min(a for a, _ in per)
        out[f"min_fde{tag}"] = min(f for _, f in per)
        if tag == "3":
            came_true = int(np.argmin([f for _, f in per]))
    out["miss"] = float(out["min_fde3"] > miss_threshold)
    out["brier"], out["nll"] = brier_nll(probs, came_true)
    return out


def constant_velocity_xy(x: float, y: float, yaw: float, v: float, n: int, dt: float) -> np.ndarray:
    """The CV baseline: (n + 1, 2) positions ``x + v cos(yaw) t``, ``y + v sin(yaw) t``."""
    t = np.arange(n + 1) * dt
    v = max(float(v), 0.0)
    return np.column_stack([x + v * math.cos(yaw) * t, y + v * math.sin(yaw) * t])


def aggregate(rows: Sequence[dict[str, float]]) -> dict[str, float]:
    """N and the mean of every metric (``miss`` -> miss rate); NaN means when empty."""
    out: dict[str, float] = {"n": len(rows)}
    for m in METRICS:
        out[m] = float(np.mean([r[m] for r in rows])) if rows else math.nan
    return out


# --- the run -----------------------------------------------------------------------------------


class JunctionIndex:
    """Distance from points to the nearest junction-lane centreline sample of a map."""

    def __init__(self, road_map: RoadMap) -> None:
        lanes = [ln for ln in road_map.lanes_of_type(DRIVABLE_LANE_TYPES) if ln.in_junction]
        pts = np.concatenate([np.column_stack([ln.x, ln.y]) for ln in lanes]) if lanes else np.zeros((0, 2))
        self.tree = cKDTree(pts) if len(pts) else None

    def near(self, xy: np.ndarray, radius: float) -> bool:
        """Any of the (N, 2) points within ``radius`` m of a junction lane."""
        if self.tree is None:
            return False
        d, _ = self.tree.query(np.asarray(xy, float), k=1)
        return bool(np.min(d) <= radius)


@dataclass
class _Pending:
    tick: int
    actor: str
    speed: float
    ours: list[Prediction]
    cv: np.ndarray
    lane_change: dict | None = None
    keep_lanes: frozenset[int] = frozenset()
    side_lanes: frozenset[int] = frozenset()


@dataclass
class QualityResult:
    samples: list[dict] = field(default_factory=list)
    latency_ms: list[float] = field(default_factory=list)
    cpu_ms: list[float] = field(default_factory=list)
    skipped: int = 0
    runs: list[dict] = field(default_factory=list)


def run_scenario(
    name: str,
    seed: int | None = None,
    seconds: float = 60.0,
    every: float = 1.0,
    horizon: float = 5.0,
    dt: float = 0.1,
    junction_radius: float = 20.0,
    result: QualityResult | None = None,
    predictor_options: dict | None = None,
) -> QualityResult:
    """Predict every ``every`` s over ``seconds`` of sim time (+ ``horizon`` to score the last ones)."""
    from services.simulator.run import SimRun
    from services.simulator.world.scenario import load_scenario
    from services.simulator.world.world import DT

    result = result if result is not None else QualityResult()
    scenario = load_scenario(name)
    run = SimRun(scenario, seed)
    predictor = Predictor(run.world.roadmap, **(predictor_options or {}))
    g = predictor.graph
    junctions = JunctionIndex(run.world.roadmap)
    n = round(horizon / dt)
    step = dt / DT
    if abs(step - round(step)) > 1e-9:
        raise ValueError(f"dt {dt} must be a multiple of the simulator tick {DT}")
    step = round(step)
    window = n * step
    predict_every = max(1, round(every / DT))
    first = predict_every  # skip t = 0 (spawn transients)
    last_predict = round(seconds / DT)
    tracks: dict[str, dict[int, tuple[float, float]]] = {}
    pending: list[_Pending] = []
    samples0, skipped0 = len(result.samples), result.skipped

    def record(gt: GroundTruth, tick: int) -> None:
        for a in gt.actors:
            if a.kind == "vehicle":
                tracks.setdefault(a.id, {})[tick] = (a.x, a.y)

    def finish(p: _Pending) -> None:
        track = tracks.get(p.actor, {})
        ticks = range(p.tick, p.tick + window + 1)
        if any(t not in track for t in ticks):
            result.skipped += 1
            return
        dense = np.array([track[t] for t in ticks])
        if len(dense) > 1 and np.max(np.hypot(*np.diff(dense, axis=0).T)) > MAX_JUMP:
            result.skipped += 1
            return
        truth = dense[::step]
        ours = score(p.ours, truth, dt)
        cv = score([(1.0, p.cv)], truth, dt)
        k3 = round(HORIZONS[0] / dt)
        end, d = truth[k3], truth[min(k3 + 1, len(truth) - 1)] - truth[k3 - 1]
        changed = False
        if p.side_lanes and math.hypot(*d) > 0.3:
            n3 = predictor.matcher.match(float(end[0]), float(end[1]), math.atan2(d[1], d[0]))
            changed = n3 is not None and int(g.lane[n3]) in p.side_lanes and int(g.lane[n3]) not in p.keep_lanes
        lane_change = None
        if p.lane_change is not None:
            fde = [float(np.hypot(*(_xy(h)[k3] - truth[k3]))) for h in p.ours]
            lane_change = {**p.lane_change, "true": int(np.argmin(fde)) in p.lane_change["hypotheses"]}
        result.samples.append(
            {
                "scenario": name,
                "seed": run.seed,
                "actor": p.actor,
                "t": p.tick * DT,
                "junction": junctions.near(dense[:: max(1, round(0.5 / DT))], junction_radius),
                "moving": p.speed >= MOVING_SPEED,
                "lane_change": changed,
                "lane_change_hypothesis": lane_change,
                "hypotheses": len(p.ours),
                "ours": ours,
                "cv": cv,
            }
        )

    gt = run.ground_truth()
    record(gt, 0)
    total = last_predict + window
    for tick in range(1, total + 1):
        gt = run.advance(None)
        record(gt, tick)
        if first <= tick <= last_predict and tick % predict_every == 0:
            t0, c0 = time.perf_counter(), time.process_time()
            out = predictor.predict(gt, horizon=horizon, dt=dt)
            result.cpu_ms.append((time.process_time() - c0) * 1e3)
            result.latency_ms.append((time.perf_counter() - t0) * 1e3)
            for a in gt.actors:
                if a.kind == "vehicle" and out.get(a.id):
                    cv = constant_velocity_xy(a.x, a.y, a.yaw, a.v, n, dt)
                    keep, side = _lanes_around(predictor, a)
                    lc = predictor.last_lane_changes.get(a.id)
                    pending.append(_Pending(tick, a.id, a.v, out[a.id], cv, lc, keep, side))
        while pending and pending[0].tick + window <= tick:
            finish(pending.pop(0))
        # Forget the track samples no pending prediction needs any more.
        if tick % 200 == 0:
            keep = pending[0].tick if pending else tick
            for tr in tracks.values():
                for t in [t for t in tr if t < keep]:
                    del tr[t]
    result.runs.append(
        {
            "scenario": name,
            "town": scenario.town,
            "seed": run.seed,
            "samples": len(result.samples) - samples0,
            "skipped": result.skipped - skipped0,
        }
    )
    return result


def _lanes_around(predictor: Predictor, actor) -> tuple[frozenset[int], frozenset[int]]:
    """Lanes of the actor's keep-lane paths, and their lateral neighbours that are not among them."""
    paths = predictor.last_paths.get(actor.id)
    node = predictor.matcher.match(actor.x, actor.y, actor.yaw)
    if not paths or node is None:
        return frozenset(), frozenset()
    g = predictor.graph
    lane0 = int(g.lane[node])
    keep = {j for p in paths if p.lanes and p.lanes[0] == lane0 for j in p.lanes}
    side = {int(t[j]) for j in keep for t in (g.lane_left, g.lane_right) if t[j] >= 0} - keep
    return frozenset(keep), frozenset(side)


def lane_change_summary(samples: Sequence[dict]) -> dict:
    """Brier / NLL of the lane-change hypotheses offered (event: it came true), with counts."""
    from services.prediction.lane_change import brier_nll as binary_scores

    offered = [s["lane_change_hypothesis"] for s in samples if s.get("lane_change_hypothesis")]
    if not offered:
        return {"offered": 0, "came_true": 0, "mean_p": math.nan, "brier": math.nan, "nll": math.nan}
    p = np.array([o["probability"] for o in offered])
    y = np.array([o["true"] for o in offered], float)
    brier, nll = binary_scores(p, y)
    return {"offered": len(offered), "came_true": int(y.sum()), "mean_p": float(p.mean()), "brier": brier, "nll": nll}


def fit_lane_change(
    scenarios: Sequence[str] = DEFAULT_SCENARIOS, seeds: Sequence[int] | None = None, seconds: float = 60.0
) -> dict:
    """Refit the lane-change logistic rule on the scenarios (every eligible vehicle gets a candidate)."""
    from services.prediction import lane_change as lcm
    from services.simulator.world.scenario import load_scenario

    default = lcm.LaneChangeModel()
    options = {"lane_change": lcm.LaneChangeModel(min_probability=0.0)}
    result = QualityResult()
    for name in scenarios:
        for seed in seeds if seeds else [load_scenario(name).seed]:
            run_scenario(name, seed, seconds, result=result, predictor_options=options)
    cand = [s["lane_change_hypothesis"] for s in result.samples if s.get("lane_change_hypothesis")]
    X = np.array([(c["rate"], c["offset"]) for c in cand], float).reshape(-1, 2)
    y = np.array([c["true"] for c in cand], float)
    beta = lcm.fit_logistic(X, y) if len(y) else np.full(3, math.nan)
    fitted = lcm.sigmoid(beta[0] + X @ beta[1:]) if len(y) else np.zeros(0)
    current = lcm.probability(default, X[:, 0], X[:, 1]) if len(y) else np.zeros(0)
    base = np.full(len(y), y.mean() if len(y) else math.nan)
    gate = current >= default.min_probability
    return {
        "candidates": len(y),
        "came_true": int(y.sum()),
        "coefficients": {"b0": float(beta[0]), "b_rate": float(beta[1]), "b_offset": float(beta[2])},
        "fitted": dict(zip(("brier", "nll"), lcm.brier_nll(fitted, y), strict=True)) if len(y) else {},
        "current": dict(zip(("brier", "nll"), lcm.brier_nll(current, y), strict=True)) if len(y) else {},
        "base_rate": dict(zip(("brier", "nll"), lcm.brier_nll(base, y), strict=True)) if len(y) else {},
        "current_gated": {
            "offered": int(gate.sum()),
            "came_true_offered": int(y[gate].sum()),
            "came_true_missed": int(y[~gate].sum()),
        },
    }


def evaluate(
    scenarios: Sequence[str] = DEFAULT_SCENARIOS,
    seeds: Sequence[int] | None = None,
    seconds: float = 60.0,
    every: float = 1.0,
    horizon: float = 5.0,
    dt: float = 0.1,
    junction_radius: float = 20.0,
    predictor_options: dict | None = None,
) -> dict:
    """Run every scenario × seed (None: each scenario's first seed); the aggregated report."""
    from services.simulator.world.scenario import load_scenario

    if horizon < max(HORIZONS) - 1e-9:
        raise ValueError(f"horizon must be >= {max(HORIZONS)} s")
    t0 = time.perf_counter()
    result = QualityResult()
    for name in scenarios:
        for seed in seeds if seeds else [load_scenario(name).seed]:
            run_scenario(name, seed, seconds, every, horizon, dt, junction_radius, result, predictor_options)
    for r in result.runs:
        mine = [s for s in result.samples if s["scenario"] == r["scenario"] and s["seed"] == r["seed"]]
        for model in MODELS:
            agg = aggregate([s[model] for s in mine])
            r[model] = {"min_fde3": agg["min_fde3"], "fde3": agg["fde3"], "miss": agg["miss"]}
    rows: dict[str, dict[str, dict[str, float]]] = {}
    for model in MODELS:
        rows[model] = {}
        for split in SPLITS:
            sel = [
                s[model]
                for s in result.samples
                if split == "all"
                or (split == "junction" and s["junction"])
                or (split == "straight" and not s["junction"])
                or (split == "moving" and s["moving"])
                or (split == "lane_change" and s.get("lane_change"))
            ]
            rows[model][split] = aggregate(sel)
    lat = result.latency_ms
    latency = {
        "frames": len(lat),
        "median_ms": float(np.median(lat)) if lat else math.nan,
        "p90_ms": float(np.percentile(lat, 90)) if lat else math.nan,
        "max_ms": float(np.max(lat)) if lat else math.nan,
        "cpu_median_ms": float(np.median(result.cpu_ms)) if result.cpu_ms else math.nan,
    }
    j_ours, j_cv, a_ours = rows["ours"]["junction"], rows["cv"]["junction"], rows["ours"]["all"]
    ratio = j_ours["min_fde3"] / j_cv["fde3"] if j_cv["fde3"] > 0 else math.nan
    checks = {
        "junction_min_fde3_m": {
            "target": f"<= {TARGETS['junction_min_fde3_m']} m",
            "value": j_ours["min_fde3"],
            "met": bool(j_ours["min_fde3"] <= TARGETS["junction_min_fde3_m"]),
        },
        "junction_min_fde3_vs_cv_fde3": {
            "target": f"<= {TARGETS['junction_min_fde3_vs_cv_fde3']}",
            "value": ratio,
            "met": bool(ratio <= TARGETS["junction_min_fde3_vs_cv_fde3"]),
        },
        "miss_rate": {
            "target": f"<= {TARGETS['miss_rate']:.0%}",
            "value": a_ours["miss"],
            "met": bool(a_ours["miss"] <= TARGETS["miss_rate"]),
        },
    }
    return {
        "scenarios": list(scenarios),
        "seconds": seconds,
        "every_s": every,
        "horizon_s": horizon,
        "dt_s": dt,
        "junction_radius_m": junction_radius,
        "runs": result.runs,
        "samples": len(result.samples),
        "skipped": result.skipped,
        "rows": rows,
        "latency": latency,
        "targets": checks,
        "lane_change_hypotheses": lane_change_summary(result.samples),
        "wall_s": time.perf_counter() - t0,
    }


# --- output ------------------------------------------------------------------------------------

_COLUMNS = (
    ("N", "n", "{:>6d}"),
    ("ADE@3", "ade3", "{:>6.2f}"),
    ("FDE@3", "fde3", "{:>6.2f}"),
    ("mADE@3", "min_ade3", "{:>6.2f}"),
    ("mFDE@3", "min_fde3", "{:>6.2f}"),
    ("ADE@5", "ade5", "{:>6.2f}"),
    ("FDE@5", "fde5", "{:>6.2f}"),
    ("mFDE@5", "min_fde5", "{:>6.2f}"),
    ("miss", "miss", "{:>6.1%}"),
    ("Brier", "brier", "{:>6.3f}"),
    ("NLL", "nll", "{:>6.2f}"),
)


def format_table(report: dict) -> str:
    """The report as a text table (metres; miss = minFDE@3 s > 2 m)."""
    head = f"{'split':<9} {'model':<5} " + " ".join(f"{h:>6}" for h, _, _ in _COLUMNS)
    lines = [head, "-" * len(head)]
    for split in SPLITS:
        for model in MODELS:
            row = report["rows"][model][split]
            cells = []
            for _, key, fmt in _COLUMNS:
                v = row[key]
                cells.append(fmt.format(int(v)) if key == "n" else ("   nan" if math.isnan(v) else fmt.format(v)))
            lines.append(f"{split:<9} {model:<5} " + " ".join(cells))
    lat = report["latency"]
    lines.append(
        f"latency (all vehicles + pedestrians per frame): median {lat['median_ms']:.2f} ms,"
        f" p90 {lat['p90_ms']:.2f} ms, max {lat['max_ms']:.2f} ms over {lat['frames']} frames"
        f" (CPU time median {lat.get('cpu_median_ms', math.nan):.2f} ms)"
    )
    lines.append(
        f"samples {report['samples']} (skipped {report['skipped']} vanished/respawned), "
        f"{len(report['runs'])} runs × {report['seconds']:g} s, wall {report['wall_s']:.1f} s"
    )
    lines.append("targets (issue):")
    for key, c in report["targets"].items():
        value = c["value"]
        shown = f"{value:.1%}" if key == "miss_rate" else f"{value:.2f}"
        lines.append(f"  {key:<30} {shown:>7}  target {c['target']:<8} {'MET' if c['met'] else 'NOT MET'}")
    lc = report.get("lane_change_hypotheses")
    if lc:
        lines.append(
            f"lane-change hypotheses: offered {lc['offered']}, came true {lc['came_true']},"
            f" mean p {lc['mean_p']:.2f}, Brier {lc['brier']:.3f}, NLL {lc['nll']:.3f} (event: it came true)"
        )
    lines.append("CV is one hypothesis: its Brier/NLL are 0 by construction.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="paas bench prediction", description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the report as JSON instead of the table")
    ap.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), help="scenario names")
    ap.add_argument("--seeds", nargs="+", type=int, default=None, help="seeds (default: each scenario's first)")
    ap.add_argument("--seconds", type=float, default=60.0, help="sim seconds of predictions per run (default 60)")
    ap.add_argument("--every", type=float, default=1.0, help="prediction period, sim s (default 1)")
    ap.add_argument("--junction-radius", type=float, default=20.0, help="junction split radius, m (default 20)")
    ap.add_argument(
        "--latency",
        action="store_true",
        help="only the latency of a synthetic frame (50 vehicles + 50 pedestrians on Town01), no scenario runs",
    )
    ap.add_argument("--repeats", type=int, default=100, help="calls timed on the synthetic frame (default 100)")
    ap.add_argument(
        "--fit-lane-change",
        action="store_true",
        help="refit the lane-change probability rule (logistic) on the scenarios and print it",
    )
    args = ap.parse_args(argv)
    if args.fit_lane_change:
        fit = fit_lane_change(args.scenarios, args.seeds, args.seconds)
        print(json.dumps(fit, indent=2))
        return 0
    from services.prediction.bench import bench, format_bench

    synthetic = bench(repeats=args.repeats)
    if args.latency:
        print(json.dumps(synthetic, indent=2) if args.json else format_bench(synthetic))
        return 0
    report = evaluate(args.scenarios, args.seeds, args.seconds, args.every, junction_radius=args.junction_radius)
    report["synthetic_latency"] = synthetic
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_table(report))
        print(format_bench(synthetic))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
