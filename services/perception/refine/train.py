"""Train the proposal refiner on simulator frames, on the CPU: ``python -m services.perception.refine.train``.

1. **Data**: the labelled frames of :mod:`services.perception.dataset` (ground-truth boxes, never the
   agent's channels) for the training scenarios and seeds (generated first when missing; deterministic).
   The benchmark's frames (each scenario's first seed, 1) are never trained on: training uses seeds 2, 3.
2. **Samples**: every frame's sweep goes through the classical detector (with its floating roof lines);
   each of its boxes is one sample
   (:mod:`.crops`: the proposal's points and context), labelled by :mod:`.targets`.
3. **Optimisation**: AdamW, one-cycle learning rate, `epochs` passes over the samples in random batches;
   loss = cross-entropy over (background, vehicle, pedestrian, cyclist) + `reg_weight` x (smooth-L1 on the
   box deltas + cross-entropy of the heading bin) of the matched samples, from their true class's head
   (no heading for pedestrians: their box is square) + binary cross-entropy of the quality logit against the BEV IoU of the
   re-fitted box with the true one (0 for background; computed on the batch's current outputs). Augmentation: a random mirror y -> -y per batch. Seeded, one thread.
4. **Output**: the weights as .npz + .json (:mod:`.weights`, no pickle), by default the shipped
   ``services/perception/refine/weights.npz``.
"""

from __future__ import annotations

import argparse
import hashlib
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import torch

from schemas.perception import Extrinsics
from services.perception.boxes import bev_iou
from services.perception.dataset import TRAINING_SCENARIOS, add_training_data_args, run_files
from services.perception.refine import weights
from services.perception.refine.crops import apply_delta, crops, mirror, proposal_array
from services.perception.refine.model import Refiner, RefinerConfig
from services.perception.refine.targets import match

SCENARIOS = (*TRAINING_SCENARIOS, "cyclist_ahead")
SEEDS = (2, 3, 4, 5)


def sweeps(path: Path) -> Iterator[tuple[np.ndarray, Extrinsics, np.ndarray, np.ndarray, np.ndarray]]:
    """(sensor-frame points (N, 4), mount, boxes (M, 7), classes (M,), returns (M,)) of each frame of a
    dataset file (:func:`services.perception.dataset.write_run`)."""
    with np.load(path, allow_pickle=False) as d:
        mx, my, mz, myaw = (float(v) for v in d["mount"])
        mount = Extrinsics(x=mx, y=my, z=mz, yaw=myaw)
        p, off, boff = d["points"], d["offsets"], d["box_offsets"]
        b, c, r = d["boxes"], d["classes"], d["returns"]
    for f in range(len(off) - 1):
        s = slice(boff[f], boff[f + 1])
        yield p[off[f] : off[f + 1]], mount, b[s], c[s], r[s]


def samples(paths: Sequence[Path]) -> dict[str, np.ndarray]:
    """Every proposal of every frame of `paths` as training arrays (crops; labels, weights, box targets)."""
    from services.perception.detector import DetectorConfig, classical

    cfg = DetectorConfig()
    keys = ("points", "mask", "global", "label", "weight", "delta", "heading_bin", "proposal", "target")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for path in paths:
        for pts, mount, boxes, classes, returns in sweeps(path):
            dets, cl = classical(pts, mount, cfg, proposals=True)
            props = proposal_array(dets)
            p, m, g = crops(cl.xyz, props)
            lab, w, dl, hb, tg = match(props, boxes, classes, returns)
            for k, v in zip(parts, (p, m, g, lab, w, dl, hb, props, tg), strict=True):
                parts[k].append(v)
    return {k: np.concatenate(v) for k, v in parts.items()}


def cached_samples(data: Path, paths: Sequence[Path]) -> dict[str, np.ndarray]:
    """:func:`samples` of `paths`, kept in `data` as an .npz keyed by the run files, the crop layout and the
    classical detector's settings (a change to any of them makes a new one)."""
    from services.perception.detector import DetectorConfig
    from services.perception.refine import crops as layout

    key = repr(
        (
            [(p.name, p.stat().st_size) for p in paths],
            layout.POINTS,
            layout.MARGIN,
            DetectorConfig(),
            "floating",
            "anchors",
        )
    )
    path = data / f"refiner-samples-{hashlib.sha256(key.encode()).hexdigest()[:16]}.npz"
    if path.is_file():
        with np.load(path, allow_pickle=False) as d:
            return {k: d[k] for k in d.files}
    out = samples(paths)
    np.savez(path, allow_pickle=False, **out)
    return out


def fit_iou(proposals: np.ndarray, delta: np.ndarray, heading_bin: np.ndarray, target: np.ndarray,
            label: np.ndarray) -> np.ndarray:  # fmt: skip
    """BEV IoU of each re-fitted box (its true class's deltas and heading bin) with its true box (0: background)."""
    boxes = apply_delta(proposals, delta, heading_bin, np.maximum(label - 1, 0))
    pairs = zip(boxes, target, label, strict=True)
    return np.array([bev_iou(tuple(b), tuple(t)) if lab > 0 else 0.0 for b, t, lab in pairs])


def loss(model: Refiner, batch: dict[str, torch.Tensor], reg_weight: float) -> tuple[torch.Tensor, dict]:
    logits, delta, heading, quality = model(batch["points"], batch["mask"], batch["global"])
    w, label = batch["weight"], batch["label"]
    ce = (torch.nn.functional.cross_entropy(logits, label, reduction="none") * w).sum() / w.sum().clamp(min=1)
    rows = torch.arange(len(label))
    cls = (label - 1).clamp(min=0)
    d, h = delta[rows, cls], heading[rows, cls]  # the true class's head
    pos = (label > 0) & (w > 0)
    oriented = pos & (label != 2)  # a pedestrian's square box has no heading to learn
    zero = delta.sum() * 0
    reg = torch.nn.functional.smooth_l1_loss(d[pos, :4], batch["delta"][pos, :4], beta=0.1) if pos.any() else zero
    if oriented.any():
        reg = reg + torch.nn.functional.smooth_l1_loss(d[oriented, 4], batch["delta"][oriented, 4], beta=0.1)
        reg = reg + torch.nn.functional.cross_entropy(h[oriented], batch["heading_bin"][oriented])
    bins = torch.argmax(h.detach(), dim=1).numpy()
    bins = np.where(label.numpy() == 2, batch["heading_bin"].numpy(), bins)
    iou = fit_iou(batch["proposal"].numpy(), d.detach().double().numpy(), bins, batch["target"].numpy(), label.numpy())
    bce = torch.nn.functional.binary_cross_entropy_with_logits(quality, torch.from_numpy(iou).float(), weight=w)
    total = ce + reg_weight * reg + bce
    return total, {"ce": ce.item(), "reg": reg.item(), "quality": bce.item()}


def train(data: dict[str, np.ndarray], epochs: int, batch: int, lr: float, reg_weight: float, seed: int) -> Refiner:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = Refiner(RefinerConfig())
    n = len(data["label"])
    steps = epochs * max(n // batch, 1)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.1)
    t = {k: torch.from_numpy(v) for k, v in data.items()}
    k = 0
    for epoch in range(epochs):
        order = rng.permutation(n)
        run = {"ce": 0.0, "reg": 0.0, "quality": 0.0}
        for i in range(max(n // batch, 1)):
            idx = torch.from_numpy(order[i * batch : (i + 1) * batch])
            b = {name: v[idx] for name, v in t.items()}
            if rng.random() < 0.5:  # mirror y -> -y (the heading change and lateral shift flip with it)
                p, g = mirror(b["points"].numpy(), b["global"].numpy())
                b["points"], b["global"] = torch.from_numpy(p), torch.from_numpy(g)
                b["delta"] = b["delta"] * torch.tensor([1.0, -1.0, 1.0, 1.0, -1.0])  # dv and the residual flip
                for name in ("proposal", "target"):  # y and yaw (columns 1, 2) flip
                    b[name] = b[name] * torch.tensor(
                        [1.0, -1.0, -1.0] + [1.0] * (b[name].shape[1] - 3), dtype=b[name].dtype
                    )
            model.train()
            total, parts = loss(model, b, reg_weight)
            opt.zero_grad(set_to_none=True)
            total.backward()
            opt.step()
            sched.step()
            k += 1
            run = {m: run[m] + parts[m] for m in run}
        nb = max(n // batch, 1)
        print(f"epoch {epoch:3d}  " + "  ".join(f"{m} {v / nb:.4f}" for m, v in run.items()), flush=True)
    model.eval()
    return model


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m services.perception.refine.train", description=__doc__,
                                formatter_class=argparse.RawTextHelpFormatter)  # fmt: skip
    add_training_data_args(p, SCENARIOS, SEEDS)
    p.add_argument("--epochs", type=int, default=16)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--reg-weight", type=float, default=2.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=weights.DEFAULT)
    args = p.parse_args(argv)
    if 1 in args.seeds:
        print("warning: seed 1 is the benchmark's held-out seed", flush=True)
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    files = run_files(args.data, args.scenarios, args.seeds, args.seconds, args.every)
    data = cached_samples(args.data, files)
    counts = np.bincount(data["label"], minlength=4)
    print(f"{len(data['label'])} proposals from {len(files)} runs (background, vehicle, pedestrian, cyclist: "
          f"{', '.join(str(int(c)) for c in counts)}) in {time.perf_counter() - t0:.0f} s", flush=True)  # fmt: skip
    t1 = time.perf_counter()
    model = train(data, args.epochs, args.batch, args.lr, args.reg_weight, args.seed)
    minutes = (time.perf_counter() - t1) / 60
    meta = {
        "runs": [f.name for f in files],
        "proposals": len(data["label"]),
        "labels": [int(c) for c in counts],
        "epochs": args.epochs,
        "batch": args.batch,
        "lr": args.lr,
        "reg_weight": args.reg_weight,
        "seed": args.seed,
        "threads": args.threads,
        "train_minutes": round(minutes, 2),
    }
    weights.save(model, args.out, meta)
    print(f"saved {args.out} ({args.out.stat().st_size / 1e6:.2f} MB) after {minutes:.1f} min of training", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
