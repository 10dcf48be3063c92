"""Train the learned LiDAR detector on simulator frames, on the CPU: ``python -m services.perception.learned.train``.

1. **Data**: the labelled frames of :mod:`services.perception.dataset` (ground-truth boxes, never the
   agent's channels) for the training scenarios and seeds; missing run files are generated first
   (deterministic per scenario and seed). The benchmark's frames (each scenario's first seed, 1) are
   never trained on: training uses seeds 2 and 3.
2. **Augmentation** (PointPillars sec. 3.3, reduced): a random rotation of the whole sweep about the
   sensor's vertical axis and a random mirror y -> -y, applied to points and boxes alike. Each step sees
   a random `window` (64 x 64 m by default, aligned with the full grid's stride-8 cells) of the sweeps:
   the network is fully convolutional and its point features are absolute, so it runs on the full
   140.8 m grid at inference while training costs ~5x less per sweep.
3. **Optimisation**: AdamW, one-cycle learning rate, `steps` steps of `batch` sweeps, loss of
   :mod:`.targets` (focal heatmap loss + L1 box regression). Seeded (torch, numpy), one CPU thread.
4. **Output**: the weights as .npz + .json (:mod:`.weights`, no pickle), by default the shipped
   ``services/perception/learned/weights.npz``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from services.perception.dataset import TRAINING_SCENARIOS, add_training_data_args, run_files
from services.perception.learned import weights
from services.perception.learned.model import ModelConfig, PillarNet, collate
from services.perception.learned.pillars import Grid, voxelise
from services.perception.learned.targets import Targets, encode, loss

SCENARIOS = TRAINING_SCENARIOS
SEEDS = (2, 3)


@dataclass
class Frame:
    """One labelled sweep in the body frame."""

    points: np.ndarray  # (N, 4) float32 x, y, z (above the ground), intensity
    boxes: np.ndarray  # (M, 7) float32
    classes: np.ndarray  # (M,) int
    returns: np.ndarray  # (M,) int


def read_run(path: Path) -> list[Frame]:
    """The frames of one dataset file (:func:`services.perception.dataset.write_run`), body frame."""
    d = np.load(path, allow_pickle=False)
    mx, my, mz, myaw = (float(v) for v in d["mount"])
    c, s = math.cos(myaw), math.sin(myaw)
    p = d["points"]
    body = np.empty_like(p)
    body[:, 0] = mx + c * p[:, 0] - s * p[:, 1]
    body[:, 1] = my + s * p[:, 0] + c * p[:, 1]
    body[:, 2] = mz + p[:, 2]
    body[:, 3] = p[:, 3]
    off, boff = d["offsets"], d["box_offsets"]
    return [
        Frame(body[off[f] : off[f + 1]], d["boxes"][boff[f] : boff[f + 1]], d["classes"][boff[f] : boff[f + 1]],
              d["returns"][boff[f] : boff[f + 1]])
        for f in range(len(off) - 1)
    ]  # fmt: skip


def augment(f: Frame, rng: np.random.Generator) -> Frame:
    """Random rotation about z and random mirror of one frame (points and boxes together)."""
    a = rng.uniform(-math.pi, math.pi)
    flip = rng.random() < 0.5
    c, s = math.cos(a), math.sin(a)
    p, b = f.points.copy(), f.boxes.copy()
    if flip:
        p[:, 1] *= -1
        b[:, 1] *= -1
        b[:, 6] *= -1
    x, y = p[:, 0].copy(), p[:, 1].copy()
    p[:, 0], p[:, 1] = c * x - s * y, s * x + c * y
    bx, by = b[:, 0].copy(), b[:, 1].copy()
    b[:, 0], b[:, 1] = c * bx - s * by, s * bx + c * by
    b[:, 6] = (b[:, 6] + a + math.pi) % (2 * math.pi) - math.pi
    return Frame(p, b, f.classes, f.returns)


def window(rng: np.random.Generator, full: Grid, extent: float) -> Grid:
    """A random training window of half side `extent` inside the full grid, aligned with its stride-8 cells."""
    align = 8 * full.pillar
    k = int((full.extent - extent) // align)
    cx, cy = (float(v) * align for v in rng.integers(-k, k + 1, 2))
    return dataclasses.replace(full, extent=extent, cx=cx, cy=cy)


def step(model: PillarNet, opt: torch.optim.Optimizer, frames: list[Frame], grid: Grid | None = None):
    """One optimisation step on a batch of frames, on `grid` (default: the model's); the loss before the
    step and its parts."""
    cfg = model.config if grid is None else dataclasses.replace(model.config, grid=grid)
    pil = [voxelise(f.points, cfg.grid) for f in frames]
    tg: list[Targets] = [encode(f.boxes, f.classes, f.returns, cfg) for f in frames]
    model.train()
    heat, reg = model(*collate(pil, cfg.grid), batch=len(frames), n=cfg.grid.n)
    total, parts = loss(heat, reg, tg)
    opt.zero_grad(set_to_none=True)
    total.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
    opt.step()
    return total.detach().item(), parts


def dataset(data: Path, scenarios: Sequence[str], seeds: Sequence[int], seconds: float, every: int) -> list[Frame]:
    """All training frames, generating any missing run file first."""
    return [f for path in run_files(data, scenarios, seeds, seconds, every) for f in read_run(path)]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m services.perception.learned.train", description=__doc__,
                                formatter_class=argparse.RawTextHelpFormatter)  # fmt: skip
    add_training_data_args(p, SCENARIOS, SEEDS)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--window", type=float, default=32.0, help="half side of the random training windows, m")
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--max-minutes", type=float, default=30.0, help="stop early (and say so) after this long")
    p.add_argument("--out", type=Path, default=weights.DEFAULT)
    args = p.parse_args(argv)
    if args.seeds and 1 in args.seeds:
        print("warning: seed 1 is the benchmark's held-out seed", flush=True)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    frames = dataset(args.data, args.scenarios, args.seeds, args.seconds, args.every)
    # Frames without any positive still teach the background; keep them all.
    print(f"{len(frames)} frames, {sum(int((f.returns >= 3).sum()) for f in frames)} positive objects", flush=True)
    model = PillarNet(ModelConfig())
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.steps, pct_start=0.1)
    t0 = time.perf_counter()
    run, parts_run = 0.0, {"focal": 0.0, "reg": 0.0}
    done = 0
    for k in range(args.steps):
        if time.perf_counter() - t0 > 60 * args.max_minutes:
            print(f"stopping early at step {k} of {args.steps}: --max-minutes {args.max_minutes} reached", flush=True)
            break
        done = k + 1
        idx = rng.choice(len(frames), size=args.batch, replace=False)
        grid = window(rng, model.config.grid, args.window)
        value, parts = step(model, opt, [augment(frames[i], rng) for i in idx], grid)
        sched.step()
        run = 0.98 * run + 0.02 * value if k else value
        parts_run = {n: 0.98 * parts_run[n] + 0.02 * v for n, v in parts.items()} if k else parts
        if k % 50 == 0 or k == args.steps - 1:
            el = time.perf_counter() - t0
            print(f"step {k:5d}  loss {run:.3f} (focal {parts_run['focal']:.3f} reg {parts_run['reg']:.3f})"
                  f"  lr {sched.get_last_lr()[0]:.2e}  {el / 60:.1f} min", flush=True)  # fmt: skip
    minutes = (time.perf_counter() - t0) / 60
    meta = {
        "frames": len(frames),
        "scenarios": list(args.scenarios),
        "seeds": list(args.seeds),
        "seconds": args.seconds,
        "every": args.every,
        "steps": done,
        "planned_steps": args.steps,
        "batch": args.batch,
        "lr": args.lr,
        "window": args.window,
        "seed": args.seed,
        "threads": args.threads,
        "train_minutes": round(minutes, 1),
        "final_loss": round(run, 4),
    }
    weights.save(model, args.out, meta)
    print(f"saved {args.out} ({args.out.stat().st_size / 1e6:.2f} MB) after {minutes:.1f} min", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
