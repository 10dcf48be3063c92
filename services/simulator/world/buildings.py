"""Static roadside geometry for the sensors: box buildings and poles beside every road of a map.

The OpenDRIVE towns carry no building geometry, so :func:`statics_for` generates it, deterministically
from the map alone (a fixed seed per town name): walking along the outer borders of every lane outside
junctions, it proposes

* **buildings**: footprints of 8-18 m frontage and 6-14 m depth, 4-15 m tall, set back 1.5-4 m behind
  the border and aligned with the lane's heading, every 12-25 m;
* **poles** (lamp posts, signs): 0.25 x 0.25 x 4 m boxes 0.6 m behind the border, every ~25 m;

and keeps a candidate only when its whole footprint (a 5 x 5 grid of test points on it, edges
included) stays clear of every lane of the map (any type: driving, shoulder, sidewalk, junction
connectors) by a margin: a KD-tree over a grid covering every lane's surface (each centre sample
spread across the lane from border to border at <= 0.5 m steps) gives each test point's distance
to the nearest lane surface point, which must exceed the margin (and the grid's own resolution, so
that a point inside any lane, however narrow its neighbours, is never taken as clear). Candidates on
the inner side of a border fall on the lane itself and are dropped, so the rule is side-agnostic.

The boxes stand on the ground (z from 0 to `height`); the LiDAR ray-casts them with the actors.
Cached per RoadMap object (read-only arrays).
"""

from __future__ import annotations

import weakref
import zlib
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from paas.maps import RoadMap

BUILDING, POLE = 0, 1
BUILDING_MARGIN = 1.0  # m of clearance from any lane
POLE_MARGIN = 0.2  # m


@dataclass(frozen=True)
class StaticBoxes:
    """Upright boxes standing on the ground (map frame), one row per box."""

    x: np.ndarray  # centre, m
    y: np.ndarray  # centre, m
    yaw: np.ndarray  # rad
    length: np.ndarray  # along yaw, m
    width: np.ndarray  # m
    height: np.ndarray  # m
    kind: np.ndarray  # BUILDING or POLE

    @property
    def n(self) -> int:
        return len(self.x)

    def within(self, x: float, y: float, radius: float) -> np.ndarray:
        """Indices of the boxes that may reach within `radius` of (x, y)."""
        half_diag = 0.5 * np.hypot(self.length, self.width)
        d = np.hypot(self.x - x, self.y - y) - half_diag
        return np.flatnonzero(d <= radius)


def _border_samples(roadmap: RoadMap, pitch_lo: float, pitch_hi: float, rng: np.random.Generator):
    """Points on both borders of every non-junction lane every pitch_lo..pitch_hi m: x, y, heading, outward normal."""
    xs, ys, hs, nxs, nys = [], [], [], [], []
    for key in sorted(roadmap.lanes, key=lambda k: (k.road, k.section, k.lane)):
        lane = roadmap.lanes[key]
        if lane.in_junction or len(lane.x) < 2:
            continue
        n = max(int(lane.length / pitch_lo) + 1, 1)
        s = np.cumsum(rng.uniform(pitch_lo, pitch_hi, n)) - pitch_lo * 0.5
        s = s[s < lane.length]
        if len(s) == 0:
            continue
        idx = np.minimum(np.searchsorted(lane.distance, s), len(lane.x) - 1)
        h = lane.heading[idx]
        for border, sign in ((lane.left_boundary, 1.0), (lane.right_boundary, -1.0)):
            xs.append(border[idx, 0])
            ys.append(border[idx, 1])
            hs.append(h)
            # Outward: left border -> +left normal, right border -> -left normal.
            nxs.append(-np.sin(h) * sign)
            nys.append(np.cos(h) * sign)
    if not xs:
        z = np.zeros(0)
        return z, z, z, z, z
    return tuple(np.concatenate(a) for a in (xs, ys, hs, nxs, nys))


GRID = 0.5  # m: lateral step of the lane-surface grid (the centre samples are <= 0.75 m apart)


def _lane_surface(lanes) -> np.ndarray:
    """Points covering every lane's surface: each centre sample repeated across the lane, borders included."""
    pts = []
    for lane in lanes:
        if len(lane.x) == 0:
            continue
        k = max(int(np.ceil(float(np.max(lane.width)) / GRID)), 1) + 1
        f = np.linspace(0.0, 1.0, k)[None, :, None]
        left, right = lane.left_boundary[:, None, :2], lane.right_boundary[:, None, :2]
        pts.append((left + f * (right - left)).reshape(-1, 2))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def _clear(tree: cKDTree, x, y, yaw, length, width, margin: float) -> np.ndarray:
    """Per box: True when a 5 x 5 grid of points on its footprint is clear of every lane by `margin`.

    A point inside a lane lies within sqrt(0.375^2 + 0.25^2) < 0.46 m of a surface grid point, so
    the distance required is at least that.
    """
    u = np.linspace(-0.5, 0.5, 5)
    gu, gv = np.meshgrid(u, u, indexing="ij")
    gu, gv = gu.ravel(), gv.ravel()
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    px = x[:, None] + c * (gu * length[:, None]) - s * (gv * width[:, None])
    py = y[:, None] + s * (gu * length[:, None]) + c * (gv * width[:, None])
    d, _ = tree.query(np.column_stack((px.ravel(), py.ravel())))
    ok = d > max(margin, 0.46)
    return ok.reshape(len(x), -1).all(axis=1)


def generate(roadmap: RoadMap, seed: int | None = None) -> StaticBoxes:
    """The roadside buildings and poles of `roadmap` (see the module doc); `seed` defaults to the town's name."""
    if seed is None:
        seed = zlib.crc32(roadmap.name.encode())
    rng = np.random.default_rng(seed)
    lanes = list(roadmap.lanes.values())
    if not lanes:
        z = np.zeros(0)
        return StaticBoxes(z, z, z, z, z, z, np.zeros(0, dtype=np.int8))
    tree = cKDTree(_lane_surface(lanes), balanced_tree=False, compact_nodes=False)  # 3x faster to build here

    bx, by, bh, bnx, bny = _border_samples(roadmap, 12.0, 25.0, rng)
    m = len(bx)
    frontage = rng.uniform(8.0, 18.0, m)
    depth = rng.uniform(6.0, 14.0, m)
    height = rng.uniform(4.0, 15.0, m)
    setback = rng.uniform(1.5, 4.0, m)
    gx = bx + bnx * (setback + 0.5 * depth)
    gy = by + bny * (setback + 0.5 * depth)
    keep_b = _clear(tree, gx, gy, bh, frontage, depth, BUILDING_MARGIN) if m else np.zeros(0, bool)

    px_, py_, ph, pnx, pny = _border_samples(roadmap, 20.0, 30.0, rng)
    k = len(px_)
    qx, qy = px_ + pnx * 0.6, py_ + pny * 0.6
    side = np.full(k, 0.25)
    keep_p = _clear(tree, qx, qy, ph, side, side, POLE_MARGIN) if k else np.zeros(0, bool)

    def cat(a, b):
        return np.concatenate((a[keep_b], b[keep_p]))

    return StaticBoxes(
        x=cat(gx, qx),
        y=cat(gy, qy),
        yaw=cat(bh, ph),
        length=cat(frontage, side),
        width=cat(depth, side),
        height=cat(height, np.full(k, 4.0)),
        kind=np.concatenate((np.full(int(keep_b.sum()), BUILDING, np.int8), np.full(int(keep_p.sum()), POLE, np.int8))),
    )


_STATICS: dict[int, StaticBoxes] = {}


def statics_for(roadmap: RoadMap) -> StaticBoxes:
    """The StaticBoxes of a RoadMap, generated once per RoadMap object."""
    key = id(roadmap)
    boxes = _STATICS.get(key)
    if boxes is None:
        boxes = generate(roadmap)
        for a in (boxes.x, boxes.y, boxes.yaw, boxes.length, boxes.width, boxes.height, boxes.kind):
            a.setflags(write=False)
        _STATICS[key] = boxes
        weakref.finalize(roadmap, _STATICS.pop, key, None)
    return boxes
