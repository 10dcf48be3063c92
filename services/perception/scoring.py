"""Scoring perception against the simulator's ground truth: BEV IoU, AP, precision/recall, MOT metrics.

* **BEV IoU** of two oriented rectangles: :func:`services.perception.boxes.bev_iou`.
* **Detection** (per sweep, body frame): ground-truth objects with at least `min_points` LiDAR returns
  are the positives; those in range with fewer are "don't care" (a detection on them is neither a
  true nor a false positive). Matching as in PASCAL VOC / KITTI: detections by descending confidence,
  each to the unmatched positive of its class with the highest IoU >= threshold. AP is the area under
  the all-point interpolated precision-recall curve (VOC 2010+). Also precision/recall of all the
  detector's output at that threshold, and with a centre-distance criterion instead of IoU.
* **Tracking** (per sweep, map frame; CLEAR MOT, Bernardin & Stiefelhagen 2008): confirmed tracks are
  matched to positives of the same class group by the Hungarian algorithm on centre distance (at most
  `track_gate` m); MOTA = 1 - (FN + FP + IDSW) / GT, an id switch being a positive matched to another
  track than at its previous match; position, speed and heading errors over the matches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from services.perception.boxes import bev_iou

IOU_THRESHOLD = {"vehicle": 0.5, "pedestrian": 0.3, "cyclist": 0.3}
CENTRE_THRESHOLD = {"vehicle": 2.0, "pedestrian": 1.0, "cyclist": 1.0}
RANGE_BINS = ((0.0, 30.0), (30.0, 50.0), (50.0, math.inf))


@dataclass
class Truth:
    """One ground-truth object of a sweep (body frame for detection, map frame for tracking)."""

    id: str
    kind: str
    x: float
    y: float
    yaw: float
    length: float
    width: float
    points: int
    range: float
    vx: float = 0.0
    vy: float = 0.0


@dataclass
class DetectionScore:
    """Accumulates detections over sweeps; AP and P/R per class and range bin."""

    min_points: int = 3
    iou: dict[str, float] = field(default_factory=lambda: dict(IOU_THRESHOLD))  # BEV IoU threshold per class
    # per class: list of (confidence, tp, range) of every detection not on a don't-care object
    dets: dict[str, list[tuple[float, bool, float]]] = field(default_factory=dict)
    positives: dict[str, list[float]] = field(default_factory=dict)  # ranges of the positives
    centre_tp: dict[str, int] = field(default_factory=dict)
    centre_fp: dict[str, int] = field(default_factory=dict)

    def add(self, detections, truths: list[Truth]) -> None:
        """One sweep: `detections` are DetectedObject (body frame), `truths` in the same frame."""
        for kind in IOU_THRESHOLD:
            ds = sorted((d for d in detections if d.kind == kind), key=lambda d: -d.confidence)
            pos = [t for t in truths if t.kind == kind and t.points >= self.min_points]
            care = [t for t in truths if t.kind == kind and t.points < self.min_points]
            self.positives.setdefault(kind, []).extend(t.range for t in pos)
            rows = self.dets.setdefault(kind, [])
            used = [False] * len(pos)
            used_c = [False] * len(pos)
            thr, cthr = self.iou[kind], CENTRE_THRESHOLD[kind]
            for d in ds:
                box = (d.x, d.y, d.yaw, d.length, d.width)
                rng = math.hypot(d.x, d.y)
                ious = [bev_iou(box, (t.x, t.y, t.yaw, t.length, t.width)) for t in pos]
                best, bi = -1.0, -1
                for i, v in enumerate(ious):
                    if not used[i] and v >= thr and v > best:
                        best, bi = v, i
                # Centre-distance matching (independent of IoU).
                dist = [math.hypot(d.x - t.x, d.y - t.y) for t in pos]
                ci = min(
                    (i for i in range(len(pos)) if not used_c[i] and dist[i] <= cthr), key=lambda i: dist[i], default=-1
                )
                on_care = any(
                    bev_iou(box, (t.x, t.y, t.yaw, t.length, t.width)) > 0.0 or math.hypot(d.x - t.x, d.y - t.y) <= cthr
                    for t in care
                )
                if bi >= 0:
                    used[bi] = True
                    rows.append((d.confidence, True, rng))
                elif not on_care:
                    rows.append((d.confidence, False, rng))
                if ci >= 0:
                    used_c[ci] = True
                    self.centre_tp[kind] = self.centre_tp.get(kind, 0) + 1
                elif not on_care:
                    self.centre_fp[kind] = self.centre_fp.get(kind, 0) + 1

    def ap(self, kind: str, lo: float = 0.0, hi: float = math.inf) -> float:
        """All-point interpolated AP of `kind` for objects (and detections) with range in [lo, hi)."""
        rows = [r for r in self.dets.get(kind, []) if lo <= r[2] < hi]
        npos = sum(1 for r in self.positives.get(kind, []) if lo <= r < hi)
        if npos == 0:
            return float("nan")
        if not rows:
            return 0.0
        rows.sort(key=lambda r: -r[0])
        tp = np.cumsum([r[1] for r in rows])
        fp = np.cumsum([not r[1] for r in rows])
        recall = tp / npos
        precision = tp / np.maximum(tp + fp, 1)
        mrec = np.concatenate(([0.0], recall, [1.0]))
        mpre = np.concatenate(([0.0], precision, [0.0]))
        mpre = np.maximum.accumulate(mpre[::-1])[::-1]
        i = np.flatnonzero(mrec[1:] != mrec[:-1])
        return float(np.sum((mrec[i + 1] - mrec[i]) * mpre[i + 1]))

    def precision_recall(self, kind: str, lo: float = 0.0, hi: float = math.inf) -> tuple[float, float]:
        """Precision and recall at the IoU threshold of all detections, for range in [lo, hi)."""
        rows = [r for r in self.dets.get(kind, []) if lo <= r[2] < hi]
        tp = sum(1 for r in rows if r[1])
        npos = self.count(kind, lo, hi)
        return (tp / len(rows) if rows else float("nan"), tp / npos if npos else float("nan"))

    def centre_precision_recall(self, kind: str) -> tuple[float, float]:
        tp, fp = self.centre_tp.get(kind, 0), self.centre_fp.get(kind, 0)
        npos = len(self.positives.get(kind, []))
        return (tp / (tp + fp) if tp + fp else float("nan"), tp / npos if npos else float("nan"))

    def count(self, kind: str, lo: float = 0.0, hi: float = math.inf) -> int:
        return sum(1 for r in self.positives.get(kind, []) if lo <= r < hi)


@dataclass
class TrackingScore:
    """CLEAR-MOT style accumulation over sweeps of one or more sequences."""

    min_points: int = 3
    track_gate: dict[str, float] = field(default_factory=lambda: {"vehicle": 2.0, "pedestrian": 1.0, "cyclist": 1.0})
    gt: int = 0
    fn: int = 0
    fp: int = 0
    idsw: int = 0
    frames: int = 0
    pos_err: list[float] = field(default_factory=list)
    speed_err: dict[str, list[float]] = field(default_factory=dict)
    vel_err: list[float] = field(default_factory=list)
    yaw_err: list[float] = field(default_factory=list)
    _last: dict[str, str] = field(default_factory=dict)

    def new_sequence(self) -> None:
        self._last = {}

    def add(self, tracks, truths: list[Truth]) -> None:
        """One sweep: `tracks` are TrackedObject, `truths` in the map frame."""
        self.frames += 1
        pos = [t for t in truths if t.points >= self.min_points]
        care = [t for t in truths if t.points < self.min_points]
        self.gt += len(pos)
        nt, ng = len(tracks), len(pos)
        matched_t, matched_g = set(), set()
        if nt and ng:
            cost = np.full((nt, ng), 1e9)
            for i, tr in enumerate(tracks):
                for j, g in enumerate(pos):
                    same = (tr.kind == "vehicle") == (g.kind == "vehicle")
                    d = math.hypot(tr.x - g.x, tr.y - g.y)
                    if same and d <= self.track_gate.get(g.kind, 1.0):
                        cost[i, j] = d
            r, c = linear_sum_assignment(cost)
            for i, j in zip(r, c, strict=True):
                if cost[i, j] >= 1e9:
                    continue
                tr, g = tracks[i], pos[j]
                matched_t.add(i)
                matched_g.add(j)
                if g.id in self._last and self._last[g.id] != tr.id:
                    self.idsw += 1
                self._last[g.id] = tr.id
                self.pos_err.append(math.hypot(tr.x - g.x, tr.y - g.y))
                gv = math.hypot(g.vx, g.vy)
                self.speed_err.setdefault(g.kind, []).append(tr.v - gv)
                tvx, tvy = tr.v * math.cos(tr.yaw), tr.v * math.sin(tr.yaw)
                self.vel_err.append(math.hypot(tvx - g.vx, tvy - g.vy))
                if gv > 1.0:
                    self.yaw_err.append(abs((tr.yaw - g.yaw + math.pi) % (2 * math.pi) - math.pi))
        self.fn += ng - len(matched_g)
        for i, tr in enumerate(tracks):
            if i in matched_t:
                continue
            if any(math.hypot(tr.x - g.x, tr.y - g.y) <= self.track_gate.get(g.kind, 1.0) + 1.0 for g in care):
                continue
            self.fp += 1

    @property
    def mota(self) -> float:
        return 1.0 - (self.fn + self.fp + self.idsw) / self.gt if self.gt else float("nan")


def rmse(values) -> float:
    a = np.asarray(list(values), dtype=float)
    return float(np.sqrt(np.mean(a * a))) if len(a) else float("nan")
