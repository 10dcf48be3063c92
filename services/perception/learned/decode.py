"""From head outputs to boxes: heatmap peaks (3 x 3 max-pooling, CenterNet sec. 4) and circle NMS.

A cell is a peak of class k when its sigmoid score is the maximum of its 3 x 3 neighbourhood and above
`threshold`; the `top_k` best peaks are decoded (offsets, height, exp of the log sizes, heading from
(sin 2 yaw, cos 2 yaw)). Duplicates are then removed by greedy circle NMS per class (CenterPoint: a box
is dropped when its centre lies within the class's radius of a better kept one), vectorised as a
distance matrix.
"""

from __future__ import annotations

import numpy as np
import torch

from services.perception.learned.model import CLASSES, ModelConfig
from services.perception.learned.targets import yaw_of

NMS_RADIUS = {"vehicle": 1.5, "pedestrian": 0.35, "cyclist": 0.6}
"""Circle NMS radius per class, m."""


def peaks(heat_logits: torch.Tensor, threshold: float, top_k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(score, class, flat cell) of the 3 x 3 local maxima above `threshold` of one (C, m, m) heatmap."""
    p = torch.sigmoid(heat_logits[None])
    keep = torch.nn.functional.max_pool2d(p, 3, stride=1, padding=1) == p
    s = (p * keep)[0].flatten()
    k = min(top_k, s.numel())
    score, idx = torch.topk(s, k)
    ok = score > threshold
    score, idx = score[ok].numpy(), idx[ok].numpy()
    m2 = heat_logits.shape[1] * heat_logits.shape[2]
    return score, idx // m2, idx % m2


def boxes_at(reg: torch.Tensor, cells: np.ndarray, cfg: ModelConfig) -> np.ndarray:
    """(K, 7) boxes [x, y, z, l, w, h, yaw] decoded from the (8, m, m) regression at flat `cells`."""
    m, cell, ext = cfg.out_n, cfg.cell, cfg.grid.extent
    r = reg.flatten(1)[:, torch.from_numpy(cells.astype(np.int64))].numpy().T.astype(np.float64)
    jy, jx = cells // m, cells % m
    out = np.empty((len(cells), 7))
    out[:, 0] = (jx + r[:, 0]) * cell - ext + cfg.grid.cx
    out[:, 1] = (jy + r[:, 1]) * cell - ext + cfg.grid.cy
    out[:, 2] = r[:, 2]
    out[:, 3:6] = np.exp(np.clip(r[:, 3:6], -3.0, 3.0))
    out[:, 6] = yaw_of(r[:, 6], r[:, 7])
    return out


def circle_nms(xy: np.ndarray, score: np.ndarray, radius: float) -> np.ndarray:
    """Indices kept (best first): greedy, a centre within `radius` of a kept better one is dropped."""
    order = np.argsort(-score, kind="stable")
    d = np.hypot(*(xy[order, None, :] - xy[None, order, :]).transpose(2, 0, 1))
    close = d < radius
    alive = np.ones(len(order), dtype=bool)
    for i in range(len(order)):  # K <= top_k candidates
        if alive[i]:
            alive[i + 1 :] &= ~close[i, i + 1 :]
    return order[alive]


def decode(heat_logits, reg, cfg: ModelConfig, threshold: float = 0.1, top_k: int = 100):
    """Boxes (K, 7), class ids (K,), scores (K,) of one sweep's head outputs, after NMS per class."""
    score, cls, cells = peaks(heat_logits, threshold, top_k)
    boxes = boxes_at(reg, cells, cfg)
    keep = []
    for k, name in enumerate(CLASSES):
        idx = np.flatnonzero(cls == k)
        if len(idx):
            keep.append(idx[circle_nms(boxes[idx, :2], score[idx], NMS_RADIUS[name])])
    keep_idx = np.concatenate(keep) if keep else np.zeros(0, dtype=np.int64)
    keep_idx = keep_idx[np.argsort(-score[keep_idx], kind="stable")]
    return boxes[keep_idx], cls[keep_idx], score[keep_idx]
