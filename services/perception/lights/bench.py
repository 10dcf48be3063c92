"""`paas bench lights [--json]`: traffic-light recognition on closed-loop camera frames vs ground truth.

For each scenario with traffic lights and each seed, the ego drives the scenario with the baseline lane
follower (:func:`services.perception.drive.drive`, ground-truth lights, no planner); at every camera
instant (10 Hz) the simulator's camera renders the frame, it is JPEG-encoded as on the wire, and the
recogniser (ground-truth ego pose, or with `--pose-noise S` one perturbed by S m and S deg, 1 sigma, as a
stand-in for the localization estimate) outputs the state of the ego's light at the next junction.

Truth per frame: the World's own tables (the route's junction entries whose connector a light governs,
`LightController.light_of_lane`): the next such entry ahead and that light's state; frames with no
governed junction within `max_distance` (80 m) expect `off`. Scored: the confusion matrix over
(red, yellow, green, off) x (red, yellow, green, off, unknown), accuracy per distance bin to the stop
line (0-20, 20-40, 40-60, 60-80 m), the same restricted to *observable* frames (a head of the governing
light projects into the image with its lamp >= 4 px wide; occlusion is not excluded, so occluded frames
count against the recogniser), the safety-critical **false green when red** count, gate agreement
(same signal as the World's), and latency (decode + gate + crops + CNN) per frame; rendering and JPEG
encoding time of the camera are reported too.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

SCENARIOS = (
    "red_light_queue",
    "unprotected_left_turn",
    "right_turn_nearby_vehicle",
    "red_light_runner",
    "junction_pedestrians",
    "long_route_mixed",
)
TRUTH = ("red", "yellow", "green", "off")
PRED = ("red", "yellow", "green", "off", "unknown")
BINS = (0.0, 20.0, 40.0, 60.0, 80.0)
LAMP_PX = 4.0  # the target holds wherever the lamp spans >= 4 px
_SIM = {0: "green", 1: "yellow", 2: "red", 3: "off"}


def _world_entries(world) -> list[tuple[float, int]]:
    """(route s, light index) of every junction entry of the route that a light governs, per the World."""
    el, es = world.route_entry_lane, world.route_entry_s
    out = {}
    for lane, s in zip(el, es, strict=True):
        if lane >= 0 and world.lights.light_of_lane[lane] >= 0:
            out[float(s)] = int(world.lights.light_of_lane[lane])
    return sorted(out.items())


def _truth(world, entries, gate) -> tuple[str, str | None, float]:
    """(state, signal id, route distance to the stop line) of the ego's governing light per the World."""
    x, y = world.ego.centre
    k = gate.locate(x, y)  # route point (the Route message is the world's route)
    s_ego = float(world.map_route.s[k])
    for s, li in entries:
        d = s - s_ego
        if d > -0.5:
            if d > gate.max_distance:
                break
            return _SIM[int(world.lights.state[li])], world.lights.ids[li], d
    return "off", None, math.inf


def _observable(cam, world, li: int, pose) -> bool:
    """True when a head of light `li` projects into the image with its lamp >= LAMP_PX wide (occlusion ignored)."""
    from services.perception.lights.roi import SignalModel, housing_roi
    from services.simulator.sensors.camera import HOUSING

    ls = cam.lights_of(world)
    c = cam.config
    cx, cy = cam.camera_centre(pose)
    for k in np.flatnonzero(cam.lights_owner == li):
        roi, _ = housing_roi(float(ls.x[k]), float(ls.y[k]), pose, cam.K, c.mount, c.width, c.height, SignalModel())
        depth = math.hypot(float(ls.x[k]) - cx, float(ls.y[k]) - cy)
        if roi is not None and 2.0 * cam.K[0, 0] * HOUSING.lamp_radius / max(depth, 1e-3) >= LAMP_PX:
            return True
    return False


def run(names=SCENARIOS, seeds=(1, 2), seconds: float = 60.0, log=None, pose_noise: float = 0.0) -> dict:
    from schemas.camera import decode_image  # noqa: F401  (decode cost is inside observe)
    from services.perception.drive import drive
    from services.perception.lights.recognizer import LightRecognizer
    from services.simulator.sensors.camera import camera_for

    conf = np.zeros((len(TRUTH), len(PRED)), dtype=np.int64)
    rng = np.random.default_rng(0)
    conf_obs = np.zeros_like(conf)  # frames whose governing light has a head in view with a lamp >= 4 px
    bins = np.zeros((len(BINS) - 1, 2), dtype=np.int64)  # correct, total (frames with a governing light)
    lat, render, encode = [], [], []
    gate_agree = gate_total = 0
    per_scenario = {}
    for name in names:
        for seed in seeds:
            rec = cam = None
            n0 = int(conf.sum())
            correct0 = int(np.trace(conf[:, :4]))
            for run_ in drive(name, seed, seconds, rate_hz=10.0):
                w = run_.world
                if rec is None:
                    cam = camera_for(w)
                    rec = LightRecognizer(w.roadmap, run_.route)
                    entries = _world_entries(w)
                x, y = w.ego.centre
                pose = (x, y, w.ego.state.yaw)
                seen = pose
                if pose_noise > 0:  # a localization-like error: pose_noise m (1 sigma) and pose_noise deg
                    e = rng.normal(0.0, 1.0, 3)
                    seen = (x + pose_noise * e[0], y + pose_noise * e[1], pose[2] + math.radians(pose_noise * e[2]))
                t0 = time.perf_counter()
                img = cam.render_world(w)
                t1 = time.perf_counter()
                msg = cam.image_message(img, session="bench", tick=w.tick, stamp=w.time)
                t2 = time.perf_counter()
                out = rec.observe(msg, seen)
                t3 = time.perf_counter()
                render.append(t1 - t0)
                encode.append(t2 - t1)
                lat.append(t3 - t2)
                truth, sig, dist = _truth(w, entries, rec.gate)
                conf[TRUTH.index(truth), PRED.index(out.state)] += 1
                if sig is None or _observable(cam, w, w.lights.ids.index(sig), pose):
                    conf_obs[TRUTH.index(truth), PRED.index(out.state)] += 1
                if sig is not None:
                    gate_total += 1
                    gate_agree += any(o.signal == sig for o in out.observations)
                    b = int(np.searchsorted(BINS, dist, side="right")) - 1
                    if 0 <= b < len(BINS) - 1:
                        bins[b, 1] += 1
                        bins[b, 0] += out.state == truth
            n = int(conf.sum()) - n0
            c = int(np.trace(conf[:, :4])) - correct0
            per_scenario[f"{name}/{seed}"] = {"frames": n, "accuracy": c / n if n else None}
            if log:
                log(f"{name} seed {seed}: {n} frames, accuracy {c / max(n, 1):.4f}")
    total = int(conf.sum())
    red = TRUTH.index("red")
    gov = conf[:3].sum()
    return {
        "frames": total,
        "accuracy": float(np.trace(conf[:, :4]) / total) if total else None,
        "accuracy_governed": float(np.trace(conf[:3, :3]) / gov) if gov else None,
        "false_green_when_red": int(conf[red, PRED.index("green")]),
        "red_frames": int(conf[red].sum()),
        "unknown_frames": int(conf[:, PRED.index("unknown")].sum()),
        "gate_agreement": gate_agree / gate_total if gate_total else None,
        "confusion": {t: {p: int(conf[i, j]) for j, p in enumerate(PRED)} for i, t in enumerate(TRUTH)},
        "observable_frames": int(conf_obs.sum()),
        "accuracy_observable": float(np.trace(conf_obs[:, :4]) / conf_obs.sum()) if conf_obs.sum() else None,
        "false_green_when_red_observable": int(conf_obs[red, PRED.index("green")]),
        "confusion_observable": {t: {p: int(conf_obs[i, j]) for j, p in enumerate(PRED)} for i, t in enumerate(TRUTH)},
        "by_distance": {
            f"{BINS[b]:.0f}-{BINS[b + 1]:.0f} m": {
                "frames": int(bins[b, 1]),
                "accuracy": float(bins[b, 0] / bins[b, 1]) if bins[b, 1] else None,
            }
            for b in range(len(BINS) - 1)
        },
        "latency_ms": _stats(lat),
        "render_ms": _stats(render),
        "jpeg_encode_ms": _stats(encode),
        "per_scenario": per_scenario,
    }


def _stats(xs: list[float]) -> dict:
    if not xs:
        return {}
    a = np.array(xs) * 1e3
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.4f}"


def print_table(res: dict) -> None:
    print(
        f"observable frames (a head in view, lamp >= {LAMP_PX:.0f} px; occlusion not excluded): "
        f"{res['observable_frames']}, accuracy {_fmt(res['accuracy_observable'])}, "
        f"false green when red {res['false_green_when_red_observable']}"
    )
    print(
        f"frames {res['frames']}, accuracy {_fmt(res['accuracy'])}, on governed frames {_fmt(res['accuracy_governed'])}"
    )
    print(
        f"FALSE GREEN WHEN RED: {res['false_green_when_red']} of {res['red_frames']} red frames; "
        f"unknown {res['unknown_frames']}; gate agreement {_fmt(res['gate_agreement'])}"
    )
    print("\nconfusion (rows truth, columns output)")
    print(f"{'':>8}" + "".join(f"{p:>9}" for p in PRED))
    for t in TRUTH:
        print(f"{t:>8}" + "".join(f"{res['confusion'][t][p]:>9}" for p in PRED))
    print("\naccuracy by distance to the stop line (frames with a governing light)")
    for k, v in res["by_distance"].items():
        print(f"  {k:>9}: {v['frames']:>5} frames  {_fmt(v['accuracy'])}")
    for key in ("latency_ms", "render_ms", "jpeg_encode_ms"):
        s = res[key]
        if s:
            print(f"{key:>15}: median {s['median']:.2f}  p95 {s['p95']:.2f}  max {s['max']:.2f}")
    print("\nper scenario/seed")
    for k, v in res["per_scenario"].items():
        print(f"  {k:<32} {v['frames']:>5} frames  {_fmt(v['accuracy'])}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="paas bench lights", description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    p.add_argument("--seeds", nargs="*", type=int, default=[1, 2])
    p.add_argument("--seconds", type=float, default=60.0, help="sim seconds per run (at most)")
    p.add_argument(
        "--pose-noise", type=float, default=0.0, help="perturb the recogniser's ego pose: sigma in m and in deg"
    )
    a = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    res = run(a.scenarios, tuple(a.seeds), a.seconds, log=None if a.json else print, pose_noise=a.pose_noise)
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print_table(res)
    return 0
