"""The two-stage detector as the perception core calls it: one sweep's points in, DetectedObjects out.

1. Proposals: the classical detector (:func:`services.perception.detector.classical`: ground removal,
   clustering, L-shape fit, size classes, prior-size growth), plus the roof lines it drops as floating
   (often a car behind a nearer one, its lower body hidden), and its obstacle points.
2. Crops (:mod:`.crops`) of every proposal, run through the refiner (:mod:`.model`, torch, `threads`
   CPU threads, no grad, all proposals in one batch).
3. Each proposal becomes the most probable object class, with that class's probability times the
   predicted quality of the fit (the IoU with the true box) as confidence, and the re-fitted box; below `threshold` it is dropped (most are walls, poles, hedges, fragments: the
   background class). Duplicates (two fragments of one object re-fitted onto it) are suppressed per class
   by confidence (:func:`services.perception.boxes.suppress`).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import torch

from schemas.perception import DetectedObject, Extrinsics
from services.perception.boxes import suppress
from services.perception.refine import weights
from services.perception.refine.crops import CLASSES, apply_delta, crops, proposal_array

NAME = "pointnet-refiner"


class RefinedDetector:
    def __init__(self, path: Path = weights.DEFAULT, threshold: float = 0.2, threads: int = 1):
        self.model, self.meta = weights.load(path)
        self.threshold = threshold
        self.threads = threads

    def refine(self, obstacles: np.ndarray, props: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(boxes (K, 5) x, y, yaw, length, width; class ids (K,); confidences (K,)) of the (K, 9) proposals."""
        pts, mask, glob = crops(obstacles, props)
        torch.set_num_threads(self.threads)
        with torch.inference_mode():
            logits, delta, heading, quality = self.model(
                torch.from_numpy(pts), torch.from_numpy(mask), torch.from_numpy(glob)
            )
        prob = torch.softmax(logits, dim=1).numpy()
        cls = np.argmax(prob[:, 1:], axis=1)
        rows = np.arange(len(cls))
        conf = prob[rows, 1 + cls] * torch.sigmoid(quality).numpy()
        d = delta.numpy().astype(np.float64)[rows, cls]
        heading_bin = np.argmax(heading.numpy()[rows, cls], axis=1)
        return apply_delta(props, d, heading_bin, cls), cls, conf

    def detect(
        self,
        points: np.ndarray,
        mount: Extrinsics,
        cfg,
        vertical_resolution: float = 0.0225,
        azimuth_resolution: float = 2 * math.pi / 1600,
    ) -> list[DetectedObject]:
        from services.perception.detector import classical

        dets, cl = classical(points, mount, cfg, vertical_resolution, azimuth_resolution, proposals=True)
        if not dets:
            return []
        props = proposal_array(dets)
        boxes, cls, conf = self.refine(cl.xyz, props)
        keep = (conf >= self.threshold) & (np.hypot(boxes[:, 0], boxes[:, 1]) <= cfg.max_range)
        out = []
        for c in range(len(CLASSES)):
            idx = np.flatnonzero(keep & (cls == c))
            kept = suppress([tuple(boxes[i]) for i in idx], [float(conf[i]) for i in idx])
            for i in idx[kept]:
                b, p = boxes[i], props[i]
                out.append(
                    DetectedObject(
                        kind=CLASSES[c],  # type: ignore[arg-type]
                        confidence=float(conf[i]),
                        x=float(b[0]),
                        y=float(b[1]),
                        z=0.5 * float(p[5]),
                        yaw=float(b[2]),
                        length=float(b[3]),
                        width=float(b[4]),
                        height=float(p[5]),
                        points=int(p[8]),
                    )
                )
        return out


@functools.lru_cache(maxsize=4)
def cached(path: str, threshold: float, threads: int) -> RefinedDetector:
    """One loaded detector per (weights, threshold, threads) per process."""
    return RefinedDetector(Path(path), threshold, threads)
