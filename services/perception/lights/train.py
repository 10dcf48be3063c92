"""Train the traffic-light classifier on simulator crops: `python -m services.perception.lights.train`.

Data (generated here, seeded, nothing downloaded): for every town of the `SCENARIOS` (a World of its
first scenario with seed 100, one the benchmark's closed-loop runs do not use), the ego is placed on an
approach lane of each traffic light of the map, 0-75 m before the junction connector the light governs,
looking along the lane (lateral offset +-0.6 m, heading +-3 deg); every light gets a random state (red,
yellow, green, off); a sample is kept only when the light's lamp is visible (lighting it changes pixels
in its ROI: occluded lights have no observable state); the front camera
renders the frame (NPCs and buildings included, so occluders appear as they do on the road), it
goes through JPEG (as on the wire), and the ROI of each of the light's heads (beside the stop line, far side) is cut with a pose perturbed by
0.3 m / 0.7 deg (the localization error the crop margin must absorb) and a random +-15 % scale. Labels
are the states that were set: ground truth, never an agent channel.

Training: LightNet (model.py), Adam (lr 3e-3), cross-entropy, 40 epochs of batch 128 on the CPU with
`torch.set_num_threads(1)`, brightness jitter; 15 % of the crops held out. Writes
`services/perception/lights/weights/lightnet.{npz,json}` (json: config + the training record).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from schemas.camera import decode_image
from services.perception.lights.model import CLASSES, WEIGHTS, LightNet, LightNetConfig, save
from services.perception.lights.recognizer import RecognizerConfig, crop_input
from services.perception.lights.roi import housing_roi

SCENARIOS = (
    "red_light_queue",
    "unprotected_left_turn",
    "right_turn_nearby_vehicle",
    "red_light_runner",
    "junction_pedestrians",
    "long_route_mixed",
)
TRAIN_SEED = 100
# World light codes (services.simulator.world.lights) -> CLASSES index.
OFF_CODE, RED_CODE = 3, 2
_SIM_TO_CLASS = {
    0: CLASSES.index("green"),
    1: CLASSES.index("yellow"),
    2: CLASSES.index("red"),
    3: CLASSES.index("off"),
}


def make_samples(
    names=SCENARIOS, per_light: int = 40, seed: int = 0, config: RecognizerConfig | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Network inputs (N, 3, h, w) float32, labels (N,) int64, camera-to-head distances (N,) m (see module doc)."""
    from services.simulator.sensors.camera import HOUSING, camera_for, signal_heads
    from services.simulator.world.scenario import SCENARIO_DIR, load_scenario
    from services.simulator.world.world import World

    cfg = config or RecognizerConfig()
    mc = LightNetConfig()
    rng = np.random.default_rng(seed)
    xs, ys, ds = [], [], []
    towns: set[str] = set()
    for name in names:
        sc = load_scenario(f"{SCENARIO_DIR}/{name}.yaml")
        if sc.town in towns:
            continue
        towns.add(sc.town)
        world = World(sc, seed=TRAIN_SEED)
        cam = camera_for(world)
        lc = world.lights
        net = world.net
        for li, sig in enumerate(lc.signals):
            conns = np.flatnonzero(lc.light_of_lane == li)
            conns = [int(c) for c in conns if net.predecessors[int(c)]]
            if not conns:
                continue
            for _ in range(per_light):
                # On an approach lane of the light, d m before its connector, looking along the lane.
                c = conns[int(rng.integers(len(conns)))]
                lane = net.predecessors[c][int(rng.integers(len(net.predecessors[c])))]
                d = float(rng.uniform(0.0, 75.0))
                s = float(net.length[lane]) - d
                if s < 0 and net.predecessors[lane]:
                    lane = net.predecessors[lane][0]
                    s += float(net.length[lane])
                x0, y0, h0, _ = net.pose(lane, max(s, 0.0))
                off = float(rng.uniform(-0.6, 0.6))
                pose = (
                    x0 - math.sin(h0) * off,
                    y0 + math.cos(h0) * off,
                    h0 + math.radians(float(rng.uniform(-3.0, 3.0))),
                )
                noisy = (
                    pose[0] + float(rng.normal(0, 0.3)),
                    pose[1] + float(rng.normal(0, 0.3)),
                    pose[2] + math.radians(float(rng.normal(0, 0.7))),
                )
                w, h = cam.config.width, cam.config.height
                rois = []
                for hx, hy, _ in signal_heads(world.roadmap, sig):
                    roi, size = housing_roi(hx, hy, noisy, cam.K, cam.config.mount, w, h, cfg.signal)
                    if roi is not None and size >= cfg.min_housing_px:
                        rois.append((roi, math.hypot(hx - pose[0], hy - pose[1])))
                if not rois:
                    continue
                states = rng.integers(0, 4, len(lc.ids)).astype(np.int8)
                # Visibility: lighting the lamp must change pixels inside a head's ROI (else occluded: no label).
                lc.state = states.copy()
                lc.state[li] = OFF_CODE
                dark = cam.render_world(world, pose)
                lc.state[li] = RED_CODE
                lit = cam.render_world(world, pose)
                lc.state = states
                img = (
                    dark if states[li] == OFF_CODE else lit if states[li] == RED_CODE else cam.render_world(world, pose)
                )
                rgb = decode_image(cam.image_message(img, session="train", tick=0, stamp=0.0))
                for (u0, v0, u1, v1), dist in rois:
                    diff = np.abs(lit[v0:v1, u0:u1].astype(int) - dark[v0:v1, u0:u1]).max(axis=2)
                    lamp_area = math.pi * (cam.K[0, 0] * HOUSING.lamp_radius / max(dist, 1.0)) ** 2
                    if int((diff > 40).sum()) < max(3.0, 0.3 * lamp_area):
                        continue
                    g = float(rng.uniform(-0.15, 0.15))
                    du, dv = g * (u1 - u0), g * (v1 - v0)
                    roi = (int(max(u0 - du, 0)), int(max(v0 - dv, 0)), int(min(u1 + du, w)), int(min(v1 + dv, h)))
                    if roi[2] - roi[0] < 2 or roi[3] - roi[1] < 2:
                        continue
                    xs.append(crop_input(rgb, roi, mc.input_h, mc.input_w))
                    ys.append(_SIM_TO_CLASS[int(states[li])])
                    ds.append(dist)
    return np.stack(xs), np.array(ys, dtype=np.int64), np.array(ds)


def train(x: np.ndarray, y: np.ndarray, *, epochs: int = 40, seed: int = 0, log=print) -> tuple[LightNet, dict]:
    """Fit a LightNet on (x, y) with a 15 % hold-out; returns the model and the training record."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(x))
    n_val = max(int(0.15 * len(x)), 1)
    val, tr = perm[:n_val], perm[n_val:]
    model = LightNet()
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    loss_fn = nn.CrossEntropyLoss()
    xt, yt = torch.from_numpy(x), torch.from_numpy(y)
    t0 = time.perf_counter()
    for ep in range(epochs):
        model.train()
        order = tr[rng.permutation(len(tr))]
        total = 0.0
        for b in range(0, len(order), 128):
            idx = torch.from_numpy(order[b : b + 128])
            xb = xt[idx] * torch.from_numpy(rng.uniform(0.8, 1.2, (len(idx), 1, 1, 1)).astype(np.float32))
            loss = loss_fn(model(xb.clamp(0, 1)), yt[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        sched.step()
        if ep % 10 == 9 or ep == epochs - 1:
            acc = evaluate(model, x[val], y[val])
            log(f"epoch {ep + 1:3d}  loss {total / len(tr):.4f}  held-out accuracy {acc:.4f}")
    record = {
        "samples": len(x),
        "held_out": int(n_val),
        "held_out_accuracy": round(evaluate(model, x[val], y[val]), 5),
        "epochs": epochs,
        "train_seconds": round(time.perf_counter() - t0, 1),
        "class_counts": {c: int((y == i).sum()) for i, c in enumerate(CLASSES)},
    }
    return model, record


def evaluate(model: LightNet, x: np.ndarray, y: np.ndarray) -> float:
    model.eval()
    with torch.no_grad():
        pred = model(torch.from_numpy(x)).argmax(dim=1).numpy()
    return float((pred == y).mean()) if len(y) else 0.0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=WEIGHTS, help="weights stem (writes .npz and .json)")
    p.add_argument("--per-light", type=int, default=40, help="ego poses per traffic light of each town")
    p.add_argument("--epochs", type=int, default=40)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    x, y, _ = make_samples(per_light=a.per_light, seed=a.seed)
    t_data = time.perf_counter() - t0
    print(f"{len(x)} crops in {t_data:.1f} s; per class {np.bincount(y, minlength=len(CLASSES)).tolist()}")
    model, record = train(x, y, epochs=a.epochs, seed=a.seed)
    record["data_seconds"] = round(t_data, 1)
    record["scenarios"] = list(SCENARIOS)
    record["seed_world"] = TRAIN_SEED
    model.config.train.update(record)
    npz, js = save(model, a.out)
    print(f"wrote {npz} ({npz.stat().st_size} bytes) and {js}; total {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
