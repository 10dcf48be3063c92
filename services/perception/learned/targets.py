"""Training targets and losses of the centre-heatmap head (Zhou et al. 2019, "Objects as Points", sec. 3-4).

* **Heatmap**: per class, at every head cell, max over the class's objects of a Gaussian
  exp(-|c - c_k|^2 / (2 sigma^2)) around the cell c_k holding the object's centre (1 exactly there),
  sigma = (2 r + 1) / 6 with r = 2 cells for vehicles and 1 otherwise (CenterPoint's rule of thumb).
  Objects seen by fewer than `min_points` returns are neither positives nor negatives: the 3 x 3
  cells around them carry no weight (the scoring treats them as "don't care" too).
* **Focal loss** (CornerNet / CenterNet eq. 1, alpha = 2, beta = 4) over the heatmap, normalised by the
  number of objects.
* **Regression** (L1) at the centre cells only: sub-cell offset, centre height, log size,
  (sin 2 yaw, cos 2 yaw).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from services.perception.learned.model import CLASSES, REG, ModelConfig


@dataclass
class Targets:
    heatmap: np.ndarray  # (3, m, m) float32
    weight: np.ndarray  # (m, m) float32: 0 around don't-care objects
    index: np.ndarray  # (K,) int64 flat head cell jy * m + jx of each positive
    reg: np.ndarray  # (K, 8) float32


def encode(
    boxes: np.ndarray, classes: np.ndarray, returns: np.ndarray, cfg: ModelConfig, min_points: int = 3
) -> Targets:
    """Targets of one sweep from its (M, 7) body-frame boxes [x, y, z, l, w, h, yaw], classes, return counts."""
    m, cell, ext = cfg.out_n, cfg.cell, cfg.grid.extent
    heat = np.zeros((len(CLASSES), m, m), dtype=np.float32)
    weight = np.ones((m, m), dtype=np.float32)
    fx = (boxes[:, 0] - cfg.grid.cx + ext) / cell
    fy = (boxes[:, 1] - cfg.grid.cy + ext) / cell
    jx, jy = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
    inside = (jx >= 0) & (jx < m) & (jy >= 0) & (jy < m)
    pos = inside & (returns >= min_points)
    for k in np.flatnonzero(inside & ~pos):
        weight[max(jy[k] - 1, 0) : jy[k] + 2, max(jx[k] - 1, 0) : jx[k] + 2] = 0.0
    grid = np.arange(m)
    for k in np.flatnonzero(pos):
        r = 2 if classes[k] == 0 else 1
        sigma = (2 * r + 1) / 6.0
        y0, y1, x0, x1 = max(jy[k] - r, 0), min(jy[k] + r + 1, m), max(jx[k] - r, 0), min(jx[k] + r + 1, m)
        g = np.exp(-((grid[y0:y1, None] - jy[k]) ** 2 + (grid[None, x0:x1] - jx[k]) ** 2) / (2 * sigma * sigma))
        sl = heat[int(classes[k]), y0:y1, x0:x1]
        np.maximum(sl, g.astype(np.float32), out=sl)
        weight[jy[k], jx[k]] = 1.0
    p = np.flatnonzero(pos)
    b = boxes[p]
    reg = np.empty((len(p), REG), dtype=np.float32)
    reg[:, 0] = fx[p] - jx[p]
    reg[:, 1] = fy[p] - jy[p]
    reg[:, 2] = b[:, 2]
    reg[:, 3:6] = np.log(np.maximum(b[:, 3:6], 0.05))
    reg[:, 6] = np.sin(2 * b[:, 6])
    reg[:, 7] = np.cos(2 * b[:, 6])
    return Targets(heat, weight, (jy[p] * m + jx[p]).astype(np.int64), reg)


def focal_loss(logits: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss; logits/target (B, C, m, m), weight (B, 1, m, m)."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1.0).float()
    pos_loss = -torch.log(p) * (1 - p) ** 2 * pos
    neg_loss = -torch.log(1 - p) * p**2 * (1 - target) ** 4 * (1 - pos) * weight
    return (pos_loss.sum() + neg_loss.sum()) / pos.sum().clamp(min=1.0)


def reg_loss(reg: torch.Tensor, targets: list[Targets]) -> torch.Tensor:
    """L1 between the regression map (B, 8, m, m) at the objects' centre cells and their targets."""
    rows, want = [], []
    for b, t in enumerate(targets):
        if len(t.index):
            flat = reg[b].flatten(1)  # (8, m*m)
            rows.append(flat[:, torch.from_numpy(t.index)].T)
            want.append(torch.from_numpy(t.reg))
    if not rows:
        return reg.sum() * 0.0
    got, tgt = torch.cat(rows), torch.cat(want)
    return torch.nn.functional.l1_loss(got, tgt, reduction="sum") / max(len(tgt), 1)


def loss(heat_logits, reg, targets: list[Targets], reg_weight: float = 1.0) -> tuple[torch.Tensor, dict]:
    heat = torch.from_numpy(np.stack([t.heatmap for t in targets]))
    w = torch.from_numpy(np.stack([t.weight for t in targets]))[:, None]
    fl = focal_loss(heat_logits, heat, w)
    rl = reg_loss(reg, targets)
    return fl + reg_weight * rl, {"focal": fl.detach().item(), "reg": rl.detach().item()}


def yaw_of(sin2: np.ndarray, cos2: np.ndarray) -> np.ndarray:
    """Heading in (-pi/2, pi/2] from (sin 2 yaw, cos 2 yaw)."""
    return 0.5 * np.arctan2(sin2, cos2)
