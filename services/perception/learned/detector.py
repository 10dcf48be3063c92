"""The learned detector as the perception core calls it: one sweep's points in, DetectedObjects out.

Points go to the body frame (the sweep's extrinsics, like the classical detector), are voxelised
(:mod:`.pillars`), run through the network (:mod:`.model`, torch, `threads` CPU threads, no grad) and
decoded (:mod:`.decode`). Boxes beyond `max_range`, and boxes with fewer than `min_points` returns in
their (slightly grown) footprint, are dropped; a box's `points` is that number of returns (for the
tracker and the messages).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import torch

from schemas.perception import DetectedObject, Extrinsics
from services.perception.learned import weights
from services.perception.learned.decode import decode
from services.perception.learned.model import CLASSES, collate
from services.perception.learned.pillars import voxelise

NAME = "pillarnet"


class LearnedDetector:
    def __init__(self, path: Path = weights.DEFAULT, threshold: float = 0.2, threads: int = 1, min_points: int = 2):
        self.model, self.meta = weights.load(path)
        self.threshold = threshold
        self.threads = threads
        self.min_points = min_points

    def boxes(self, xyzi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K, 7) boxes, class ids, scores of (N, 4) body-frame points."""
        cfg = self.model.config
        pil = voxelise(xyzi, cfg.grid)
        torch.set_num_threads(self.threads)
        with torch.inference_mode():
            heat, reg = self.model(*collate([pil], cfg.grid))
        return decode(heat[0], reg[0], cfg, threshold=self.threshold)

    def detect(self, points: np.ndarray, mount: Extrinsics, max_range: float = 70.0) -> list[DetectedObject]:
        from services.perception.detector import to_body

        body = to_body(points, mount).astype(np.float32)
        xyzi = np.column_stack((body, points[:, 3].astype(np.float32))) if len(points) else np.zeros((0, 4), np.float32)
        boxes, cls, score = self.boxes(xyzi)
        keep = np.hypot(boxes[:, 0], boxes[:, 1]) <= max_range
        boxes, cls, score = boxes[keep], cls[keep], score[keep]
        counts = points_in(body, boxes)
        seen = counts >= self.min_points  # a box with (almost) no return inside is a hallucination
        boxes, cls, score, counts = boxes[seen], cls[seen], score[seen], counts[seen]
        return [
            DetectedObject(
                kind=CLASSES[int(c)],  # type: ignore[arg-type]
                confidence=float(s),
                x=float(b[0]),
                y=float(b[1]),
                z=float(b[2]),
                yaw=float(b[6]),
                length=float(b[3]),
                width=float(b[4]),
                height=float(b[5]),
                points=int(n),
            )
            for b, c, s, n in zip(boxes, cls, score, counts, strict=True)
        ]


def points_in(body: np.ndarray, boxes: np.ndarray, margin: float = 0.2) -> np.ndarray:
    """Number of (N, 3) points above 0.1 m inside each of the (K, 7) boxes' BEV footprints grown by
    `margin` m per side (a box a few cm off its object's visible face still counts the face)."""
    if not len(boxes) or not len(body):
        return np.zeros(len(boxes), dtype=np.int64)
    p = body[body[:, 2] > 0.1]
    out = np.zeros(len(boxes), dtype=np.int64)
    for k, b in enumerate(boxes):  # K boxes (tens); each test vectorised over the points
        r = 0.5 * math.hypot(b[3], b[4]) + margin
        near = p[(np.abs(p[:, 0] - b[0]) <= r) & (np.abs(p[:, 1] - b[1]) <= r)]
        c, s = math.cos(b[6]), math.sin(b[6])
        u = c * (near[:, 0] - b[0]) + s * (near[:, 1] - b[1])
        v = -s * (near[:, 0] - b[0]) + c * (near[:, 1] - b[1])
        out[k] = int(np.count_nonzero((np.abs(u) <= 0.5 * b[3] + margin) & (np.abs(v) <= 0.5 * b[4] + margin)))
    return out


@functools.lru_cache(maxsize=4)
def cached(path: str, threshold: float, threads: int) -> LearnedDetector:
    """One loaded detector per (weights, threshold, threads) per process."""
    return LearnedDetector(Path(path), threshold, threads)
