"""`paas bench localization [--json] [SCENARIO ...]`: accuracy of the localization filter over the suite.

Each scenario (first seed) is driven closed loop in process on the filter's own estimate (planner
pipeline + planner core, GNSS σ 1 m and the default IMU / speedometer noise of
services/simulator/sensors/navigation.py), recording the true ego state and every sensor message.
The recorded messages are then replayed through fresh filters for the variants:

* ``ekf``: the closed-loop estimate itself (what the planner drove on), from convergence on;
* ``gnss``: the raw fixes (inverse geodetic conversion), compass heading, speedometer speed;
* ``dead reckoning``: IMU + speedometer-free integration (gyro for θ, accelerometer for v) from the
  true initial state, no GNSS at all;
* ``dropout``: the same messages with GNSS removed for 5 s from 40 % of the drive: the largest error
  during the gap and at its end;
* ``biased GNSS``: every fix shifted by (1.0, 0.5) m (a constant bias the filter cannot see).

The filter's update time is measured on the replays per tick: every `push` of the tick's messages
(prediction, accelerometer, compass, speedometer and, every other tick, GNSS updates, and the
EgoEstimate built), median and p99.
Targets: position RMSE ≤ 0.3 m, heading ≤ 1°, speed ≤ 0.1 m/s, error after the 5 s dropout ≤ 1 m,
update ≤ 0.5 ms median.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import msgspec
import numpy as np

from paas.maps.geodesy import GeoReference, to_geodetic, to_map
from schemas.navigation import GnssFix, ImuSample, SpeedSample
from services.localization.core import Localizer

TARGETS = {"position_m": 0.3, "heading_deg": 1.0, "speed_mps": 0.1, "dropout_m": 1.0, "update_ms": 0.5}
BIAS = (1.0, 0.5)
DROPOUT_S = 5.0


def drive(scenario, seed: int):
    """Closed loop on the estimate; (frames [(stamp, x, y, yaw, v)], messages per tick, closed-loop estimates, metrics)."""
    from services.planner.core.planner import Planner
    from services.planner.pipeline.agent import PipelineAgent
    from services.planner.pipeline.core import CoreConfig, PipelineCore
    from services.simulator.run import InProcessLocalization, SimRun, run_in_process

    run = SimRun(scenario, seed, session="bench")
    core = PipelineCore(run.world.roadmap, run.route, CoreConfig(speed_cap=scenario.speed_cap))
    loc = InProcessLocalization(run)
    frames, ticks = [], []

    def agent(gt):
        frames.append((gt.stamp, gt.ego.x, gt.ego.y, gt.ego.yaw, gt.ego.v))
        ticks.append(list(run.navigation()))
        return inner(gt)

    inner = PipelineAgent(core, Planner().plan, localize=loc)
    metrics = run_in_process(run, agent)
    geo = GeoReference.of(run.world.roadmap)
    return np.asarray(frames), ticks, loc.estimates, metrics, geo


def _errors(truth: np.ndarray, stamps, x, y, yaw, v):
    """Per-sample errors against the truth at the same stamps (all at tick stamps)."""
    idx = np.searchsorted(truth[:, 0], np.asarray(stamps) - 1e-6)
    idx = np.clip(idx, 0, len(truth) - 1)
    t = truth[idx]
    ep = np.hypot(np.asarray(x) - t[:, 1], np.asarray(y) - t[:, 2])
    eh = np.abs(np.remainder(np.asarray(yaw) - t[:, 3] + math.pi, 2 * math.pi) - math.pi)
    ev = np.abs(np.asarray(v) - t[:, 4])
    return ep, eh, ev


def rmse(e) -> float:
    e = np.asarray(e, dtype=float)
    return float(math.sqrt(np.mean(e * e))) if e.size else float("nan")


def replay(geo, ticks, transform=None, timing: list | None = None):
    """A fresh filter over the recorded messages; [(stamp, x, y, yaw, v, converged)] after each IMU sample."""
    loc = Localizer(geo)
    out = []
    for msgs in ticks:
        t0 = time.perf_counter()
        for m in transform(msgs) if transform else msgs:
            est = loc.push(m)
            if est is not None:
                out.append((est.stamp, est.x, est.y, est.yaw, est.v, est.converged))
        if timing is not None:
            timing.append(time.perf_counter() - t0)
    return np.asarray(out), loc


def raw_sensors(geo, ticks):
    """Raw GNSS position, compass heading and speedometer speed, each against the truth at its stamp."""
    fixes, headings, speeds = [], [], []
    for msgs in ticks:
        for m in msgs:
            if isinstance(m, GnssFix):
                x, y, _ = to_map(geo, m.latitude, m.longitude, m.altitude)
                fixes.append((m.stamp, x, y))
            elif isinstance(m, ImuSample):
                headings.append((m.stamp, 0.5 * math.pi - m.compass))
            elif isinstance(m, SpeedSample):
                speeds.append((m.stamp, m.speed))
    return np.asarray(fixes), np.asarray(headings), np.asarray(speeds)


def dead_reckoning(truth: np.ndarray, ticks, rear_to_centre: float = 1.45):
    """Integrate the IMU alone (gyro -> yaw, accelerometer x -> speed) from the true initial state."""
    t0, x, y, yaw, v = truth[0]
    t_prev, out = t0, []
    for msgs in ticks:
        for m in msgs:
            if not isinstance(m, ImuSample):
                continue
            dt = m.stamp - t_prev
            t_prev = m.stamp
            if dt > 0:
                w = m.gyro_z
                a = m.accel_x + rear_to_centre * w * w
                th = yaw + 0.5 * w * dt
                vm = max(v + 0.5 * a * dt, 0.0)
                x += dt * (vm * math.cos(th) - rear_to_centre * w * math.sin(th))
                y += dt * (vm * math.sin(th) + rear_to_centre * w * math.cos(th))
                yaw += w * dt
                v = max(v + a * dt, 0.0)
            out.append((m.stamp, x, y, yaw, v))
    return np.asarray(out)


def evaluate(scenario, seed: int) -> dict:
    truth, ticks, closed, metrics, geo = drive(scenario, seed)
    res: dict = {"scenario": scenario.name, "seed": seed, "end": metrics.end, "ds": round(metrics.driving_score, 1)}
    res["duration_s"] = float(truth[-1, 0])
    # the closed-loop estimate the planner drove on
    est = np.asarray([(e.stamp, e.x, e.y, e.yaw, e.v) for e, _ in closed if e.converged])
    ep, eh, ev = _errors(truth, est[:, 0], est[:, 1], est[:, 2], est[:, 3], est[:, 4])
    res["ekf"] = {"position_m": rmse(ep), "heading_deg": math.degrees(rmse(eh)), "speed_mps": rmse(ev)}
    res["converged_after_s"] = float(est[0, 0]) if len(est) else float("nan")
    fixes, headings, speeds = raw_sensors(geo, ticks)
    gp = _errors(truth, fixes[:, 0], fixes[:, 1], fixes[:, 2], 0 * fixes[:, 0], 0 * fixes[:, 0])[0]
    gh = _errors(truth, headings[:, 0], 0 * headings[:, 0], 0 * headings[:, 0], headings[:, 1], 0 * headings[:, 0])[1]
    idx = np.clip(np.searchsorted(truth[:, 0], speeds[:, 0] - 1e-6), 0, len(truth) - 1)
    gv = np.abs(speeds[:, 1] - truth[idx, 4])
    res["gnss"] = {"position_m": rmse(gp), "heading_deg": math.degrees(rmse(gh)), "speed_mps": rmse(gv)}
    dr = dead_reckoning(truth, ticks)
    dp, dh, dv = _errors(truth, dr[:, 0], dr[:, 1], dr[:, 2], dr[:, 3], dr[:, 4])
    res["dead_reckoning"] = {
        "position_m": rmse(dp),
        "heading_deg": math.degrees(rmse(dh)),
        "speed_mps": rmse(dv),
        "final_position_m": float(dp[-1]),
    }
    # 5 s GNSS dropout from 40 % of the drive
    t_a = 0.4 * res["duration_s"]
    t_b = t_a + DROPOUT_S

    def tunnel(msgs):
        return [m for m in msgs if not (isinstance(m, GnssFix) and t_a <= m.stamp < t_b)]

    timing: list[float] = []
    drop, _ = replay(geo, ticks, tunnel, timing)
    dp, _, _ = _errors(truth, drop[:, 0], drop[:, 1], drop[:, 2], drop[:, 3], drop[:, 4])
    gap = (drop[:, 0] >= t_a) & (drop[:, 0] <= t_b)
    end = int(np.argmin(np.abs(drop[:, 0] - t_b)))
    res["dropout"] = {
        "window_s": [round(t_a, 2), round(t_b, 2)],
        "max_error_m": float(dp[gap].max()) if gap.any() else float("nan"),
        "error_at_end_m": float(dp[end]),
        "converged_throughout": bool(drop[gap, 5].all()) if gap.any() else True,
    }

    def biased(msgs):
        out = []
        for m in msgs:
            if isinstance(m, GnssFix):
                x, y, z = to_map(geo, m.latitude, m.longitude, m.altitude)
                lat, lon, alt = to_geodetic(geo, x + BIAS[0], y + BIAS[1], z)
                m = msgspec.structs.replace(m, latitude=lat, longitude=lon, altitude=alt)
            out.append(m)
        return out

    bia, _ = replay(geo, ticks, biased)
    conv = bia[:, 5] > 0
    bp, bh, bv = _errors(truth, bia[conv, 0], bia[conv, 1], bia[conv, 2], bia[conv, 3], bia[conv, 4])
    res["biased_gnss"] = {"position_m": rmse(bp), "heading_deg": math.degrees(rmse(bh)), "speed_mps": rmse(bv)}
    res["update_ms"] = {"median": 1e3 * float(np.median(timing)), "p99": 1e3 * float(np.percentile(timing, 99))}
    return res


def summary(results: list[dict]) -> dict:
    """Suite-level numbers: RMSE pooled over scenarios (weighted by duration), worst dropout, timing."""
    w = np.asarray([r["duration_s"] for r in results])

    def pooled(variant: str, key: str) -> float:
        vals = np.asarray([r[variant][key] for r in results])
        return float(math.sqrt(np.sum(w * vals**2) / np.sum(w)))

    out = {
        v: {k: pooled(v, k) for k in ("position_m", "heading_deg", "speed_mps")}
        for v in ("ekf", "gnss", "dead_reckoning", "biased_gnss")
    }
    out["dropout_max_error_m"] = max(r["dropout"]["max_error_m"] for r in results)
    out["dropout_error_at_end_m"] = max(r["dropout"]["error_at_end_m"] for r in results)
    out["update_ms_median"] = float(np.median([r["update_ms"]["median"] for r in results]))
    out["update_ms_p99"] = float(max(r["update_ms"]["p99"] for r in results))
    out["targets"] = TARGETS
    s = out["ekf"]
    out["pass"] = bool(
        s["position_m"] <= TARGETS["position_m"]
        and s["heading_deg"] <= TARGETS["heading_deg"]
        and s["speed_mps"] <= TARGETS["speed_mps"]
        and out["dropout_max_error_m"] <= TARGETS["dropout_m"]
        and out["update_ms_median"] <= TARGETS["update_ms"]
    )
    return out


def table(results: list[dict], summ: dict) -> str:
    lines = [
        "| scenario | s | end | EKF pos m | EKF yaw ° | EKF v m/s | GNSS pos m | compass ° | speedo m/s |"
        " DR final m | dropout max m | biased pos m |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        e, g, d = r["ekf"], r["gnss"], r["dead_reckoning"]
        lines.append(
            f"| {r['scenario']} | {r['duration_s']:.0f} | {r['end']} | {e['position_m']:.3f} | {e['heading_deg']:.2f} |"
            f" {e['speed_mps']:.3f} | {g['position_m']:.2f} | {g['heading_deg']:.2f} | {g['speed_mps']:.3f} |"
            f" {d['final_position_m']:.1f} | {r['dropout']['max_error_m']:.2f} | {r['biased_gnss']['position_m']:.2f} |"
        )
    lines.append("")
    lines.append("| suite (RMSE pooled over time) | position m | heading ° | speed m/s |")
    lines.append("|---|---:|---:|---:|")
    for v, label in (
        ("ekf", "EKF (GNSS+IMU+compass+speedometer)"),
        ("gnss", "raw GNSS / compass / speedometer"),
        ("dead_reckoning", "IMU dead reckoning alone"),
        ("biased_gnss", "EKF, GNSS biased (1.0, 0.5) m"),
    ):
        s = summ[v]
        lines.append(f"| {label} | {s['position_m']:.3f} | {s['heading_deg']:.2f} | {s['speed_mps']:.3f} |")
    lines.append("")
    lines.append(
        f"5 s GNSS dropout: worst error during {summ['dropout_max_error_m']:.2f} m, at its end"
        f" {summ['dropout_error_at_end_m']:.2f} m (target ≤ 1 m); filter update median"
        f" {summ['update_ms_median']:.3f} ms, p99 {summ['update_ms_p99']:.3f} ms (target ≤ 0.5 ms median);"
        f" targets {'met' if summ['pass'] else 'NOT met'}"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from services.simulator.evaluation import resolve

    p = argparse.ArgumentParser(prog="paas bench localization", description=__doc__.split("\n\n")[0])
    p.add_argument("scenarios", nargs="*", help="scenario names or files (default: the whole suite)")
    p.add_argument("--seed", type=int, help="seed (default: each scenario's first)")
    p.add_argument("--json", dest="json_out", nargs="?", const="-", help="print (or write to FILE) the results as JSON")
    args = p.parse_args(argv)
    results = []
    t0 = time.perf_counter()
    for _path, sc in resolve(list(args.scenarios)):
        seed = sc.seed if args.seed is None else args.seed
        r = evaluate(sc, seed)
        results.append(r)
        print(
            f"{sc.name} seed {seed}: {r['end']}, EKF pos {r['ekf']['position_m']:.3f} m"
            f" ({time.perf_counter() - t0:.0f} s)",
            file=sys.stderr,
        )
    summ = summary(results)
    if args.json_out:
        doc = json.dumps({"results": results, "summary": summ}, indent=2)
        if args.json_out == "-":
            print(doc)
        else:
            Path(args.json_out).write_text(doc)
    if args.json_out != "-":
        print(table(results, summ))
    return 0
