"""Classical LiDAR object detector: ground removal, BEV clustering, L-shape box fitting, size classes.

The baseline the issue asks for beside a learned detector, pure numpy/scipy and vectorised over points,
clusters and candidate angles:

1. **Body frame and crop**: points go from the sensor frame to the vehicle body frame with the sweep's
   extrinsics (z = height above the ground under the box centre); points beyond `max_range` (BEV) or on
   the ego's own footprint are dropped.
2. **Ground removal** (after Zermas et al. 2017, "ground plane fitting"): a plane z = a x + b y + c is
   fitted by least squares to the lowest points (initial seeds: z < `seed_height`) and refitted to the
   points within `ground_band` of it, `ground_iterations` times; points more than `ground_height` above
   the final plane are obstacles. For grazing rays the band shrinks (:func:`ground_threshold`): a far
   car's bumper under the lowest ground-reaching ring is only a few cm up but ~1 m short of the ground.
3. **Clustering**: the obstacle points below `max_obstacle_z` are binned into a BEV occupancy grid of
   `cell` metres, dilated by `link` cells (beyond `link_range`; gaps up to 2 link + 1 cells join, so
   sparse far rings and dropped returns do not split an object) and its 8-connected components
   (`scipy.ndimage.label`) are the clusters.
4. **Rejection**: clusters with fewer than `min_points` points, a BEV extent above `max_extent` (walls,
   building facades) or lying under any point higher than `max_height` (buildings, poles) are dropped.
   Two people walking side by side (joined by the grid) are split at the widest empty stretch along
   their principal axis (:func:`split_walkers`); groups of people (or a person touching a car) by their
   separate upper bodies on a finer grid (:func:`split_crowds`).
5. **L-shape fitting** (Zhang et al. 2017, "Efficient L-shape fitting for vehicle detection using laser
   scanners", closeness criterion): for every candidate heading theta in [0, 90) deg at `angle_step`,
   each point's distance to the nearer of the two rectangle edges along e1 and e2 is d, and the score is
   sum(1 / max(d, d0)); the best theta gives the rectangle (all clusters and angles in one array pass).
6. **Classes by size and height** (:func:`classify`): pedestrian (footprint <= 1.2 x 1 m, up to 2.2 m
   tall, and able to reach PED_MIN_TOP: a small piece the next ring up passed over is lower than a
   person, i.e. a far car's back or corner, and is a vehicle), cyclist (1.2-2.2 m long, 0.3-1 m wide,
   1.55-2.2 m tall: a rider's head is above a car's roof; or, end-on within ~20 m, an upright back at
   least CYCLIST_BACK wide, counting the azimuth column its ends may fall between, without depth and
   lower than RIDER_TOP: wider and shorter than a person),
   vehicle (otherwise, up to `max_extent`); the rest is dropped. Far away only one or two rings reach an
   object, so the minimum-height tests use the highest the object can be without the next channel up
   having hit it (top return + range x vertical resolution).
   **Boxes**: a vehicle seen from one or two sides is shorter than it is: when both visible edges are
   short, the one nearer the prior width is taken for its back or front (one longer than the prior
   width by SIDE_MARGIN is a side); then its box is grown to the prior size (4.5 x 1.8 m) away from the
   sensor (the hidden sides are the far ones), except a side seen alone (thinner than SINGLE_FACE: an
   occluder cut it at an unknown end), grown about its middle; a cyclist's likewise to 1.8 x 0.6 m. A pedestrian's
   centre is put half a body behind the centroid of its (near-side) points. A cluster that "floats"
   (the next channel below its lowest return passes above `max_floor` there and saw nothing) is, at a
   vehicle's size, a car's roof line seen apart from its back and is dropped; a floating pedestrian is a
   body behind a car and is kept. Boxes whose centre ends up beyond `max_range` are dropped.
   Confidence (:func:`confidence`) grows with the points, 1 - exp(-n / n0) per class, and for vehicles
   with the share of the prior box actually seen (AP ranks by it: well-seen boxes first).
7. **Duplicates** (a side split by an occluder): greedy non-maximum suppression per class by point count
   (BEV IoU > 0.05 or centre inside a kept box); small non-vehicle fragments (<= FRAGMENT_POINTS points)
   inside a vehicle's box, or pedestrian-sized ones inside a cyclist's (its side seen apart), are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from schemas.perception import DetectedObject, Extrinsics
from services.perception.boxes import bev_iou, inside, suppress

PRIOR = {"vehicle": (4.5, 1.8), "pedestrian": (0.5, 0.5), "cyclist": (1.8, 0.6)}
"""Expected (length, width) per class, m (the simulator's actors; CARLA's are similar)."""
N0 = {"vehicle": 12.0, "pedestrian": 4.0, "cyclist": 6.0}
"""Points at which the confidence reaches 1 - 1/e, per class."""
PED_MIN_TOP = 1.7
"""m: a pedestrian is at least this tall (the simulator's are 1.8 m; its cars 1.5 m)."""
VEHICLE_PART = 0.3
"""m: the shortest visible piece of a vehicle kept (a far car's corner under one ring)."""
CYCLIST_BACK = 0.58
"""m: the narrowest visible back of a rider seen end-on (a bicycle with rider is 0.6 m wide, a person 0.5 m)."""
RIDER_TOP = 1.72
"""m: a rider's highest return is below this (1.7 m tall; a standing adult is 1.8 m)."""
RIDER_GAP = 0.08
"""m: end-on riders are told from people only where the azimuth columns are this close (~20 m out):
farther, one column more or less is the whole 0.1 m difference in width."""
CROWD_TOP = 1.53
"""m: a cluster whose top return is above this is taller than a car's roof (1.5 m): people, maybe touching."""
SINGLE_FACE = 0.3
"""m: a vehicle rectangle thinner than this is one face seen (no corner to anchor the box on)."""
SIDE_MARGIN = 0.05
"""m: a visible face longer than the prior width by more than this is a side, never a back or front."""


@dataclass(frozen=True)
class DetectorConfig:
    max_range: float = 70.0  # m, BEV distance from the body origin
    ego_length: float = 4.5  # m, the ego's footprint (points on it are dropped)
    ego_width: float = 1.8  # m
    seed_height: float = 0.4  # m above the mount's ground: initial ground seeds
    ground_band: float = 0.15  # m: points this close to the plane refit it
    ground_iterations: int = 2
    ground_height: float = 0.15  # m above the plane: obstacle points
    ground_range_margin: float = 2.0  # m: a grazing ray stopped this much short of the ground is an obstacle
    min_ground_height: float = 0.05  # m: the height band never shrinks below this (see ground_threshold)
    far_range: float = 50.0  # m: beyond this the next two settings apply instead (the lowest rings' ground)
    far_range_margin: float = 0.6  # m
    far_min_ground_height: float = 0.01  # m
    max_obstacle_z: float = 3.0  # m above the plane: points clustered
    cell: float = 0.2  # m, BEV grid
    link: int = 1  # cells of dilation before labelling: gaps up to (2 link + 1) cells join
    link_range: float = 0.0  # m: dilation only beyond this range (0: everywhere; near, the dense returns need none)
    min_points: int = 3
    max_extent: float = 9.0  # m, longest BEV side of a kept cluster
    max_height: float = 3.0  # m, tallest point of a kept cluster (= max_obstacle_z: nothing in between is unseen)
    max_vehicle_width: float = 3.0  # m, widest visible vehicle rectangle kept
    max_floor: float = 0.9  # m: a cluster the next channel down would have hit above this "floats"
    angle_step_deg: float = 2.0
    closeness_d0: float = 0.02  # m
    # Which detector :func:`detect` runs: "classical" (this module) or "learned"
    # (services.perception.learned: PointPillars-style network; the settings above but max_range unused).
    kind: str = "classical"
    weights: str = ""  # learned: .npz path ("" = the shipped services/perception/learned/weights.npz)
    threshold: float = 0.3  # learned: minimum heatmap score of a detection
    threads: int = 1  # learned, refined: torch CPU threads
    # refined (services.perception.refine: the classical boxes re-scored and re-fitted by a point network)
    refine_weights: str = ""  # .npz path ("" = the shipped services/perception/refine/weights.npz)
    refine_threshold: float = 0.2  # minimum confidence of a refined detection

    def validate(self) -> None:
        if self.max_range <= 0 or self.cell <= 0 or self.angle_step_deg <= 0 or self.min_points < 1:
            raise ValueError("detector: max_range, cell, angle_step_deg > 0 and min_points >= 1")
        if not 0 < self.ground_height < self.max_obstacle_z:
            raise ValueError("detector: need 0 < ground_height < max_obstacle_z")
        if self.kind not in DETECTORS:
            raise ValueError(f"detector: kind must be one of {', '.join(DETECTORS)}")
        if self.kind == "learned":
            learned(self)  # loads the weights now: a missing or corrupt file fails at start (WeightsError)
        if self.kind == "refined":
            refined(self)

    @property
    def name(self) -> str:
        """The detector's name in Detections.detector."""
        return {"classical": "classical", "learned": "pillarnet", "refined": "pointnet-refiner"}[self.kind]


DETECTORS = ("classical", "learned", "refined")
DEFAULT_DETECTOR = "refined"
"""The detector the closed loop runs by default (the perception service's `detector`, the in-process pipeline):
the two-stage torch detector (:mod:`services.perception.refine`: the classical boxes re-scored and re-fitted by a
point network), AP 0.915 / 0.919 on the held-out seed against the classical baseline's 0.903 / 0.908."""


def refined(cfg: DetectorConfig):
    """The (cached) two-stage detector of `cfg`: classical proposals refined by a point network (torch)."""
    from services.perception.refine import weights
    from services.perception.refine.detector import cached

    return cached(cfg.refine_weights or str(weights.DEFAULT), cfg.refine_threshold, cfg.threads)


def learned(cfg: DetectorConfig):
    """The (cached) learned detector of `cfg` (imports torch only when asked for)."""
    from services.perception.learned import weights
    from services.perception.learned.detector import cached

    return cached(cfg.weights or str(weights.DEFAULT), cfg.threshold, cfg.threads)


@dataclass
class Clusters:
    """The intermediate result (for tests and tuning): obstacle points and their cluster ids."""

    xyz: np.ndarray  # (M, 3) obstacle points, body frame, z above the ground plane
    cluster: np.ndarray  # (M,) cluster id (0..K-1) of each obstacle point, -1 when rejected
    ground_plane: tuple[float, float, float]  # a, b, c of z = a x + b y + c (body frame)
    ground_points: int


def to_body(points: np.ndarray, mount: Extrinsics) -> np.ndarray:
    """(N, >=3) sensor-frame points -> (N, 3) body-frame points (mount yaw and offset; no roll/pitch)."""
    c, s = math.cos(mount.yaw), math.sin(mount.yaw)
    x, y, z = (points[:, i].astype(np.float64) for i in range(3))
    return np.column_stack((mount.x + c * x - s * y, mount.y + s * x + c * y, mount.z + z))


def fit_ground(
    xyz: np.ndarray, cfg: DetectorConfig, sensor_z: float = 0.0
) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Boolean ground mask and the plane (a, b, c), z = a x + b y + c (see the module doc); `sensor_z`:
    the sensor's height in the frame of `xyz` (0: a fixed `ground_height` band)."""
    plane = (0.0, 0.0, 0.0)
    seeds = xyz[:, 2] < cfg.seed_height
    for _ in range(cfg.ground_iterations):
        if seeds.sum() < 3:
            break
        p = xyz[seeds]
        A = np.column_stack((p[:, 0], p[:, 1], np.ones(len(p))))
        sol, *_ = np.linalg.lstsq(A, p[:, 2], rcond=None)
        plane = (float(sol[0]), float(sol[1]), float(sol[2]))
        seeds = np.abs(xyz[:, 2] - (plane[0] * xyz[:, 0] + plane[1] * xyz[:, 1] + plane[2])) < cfg.ground_band
    height = xyz[:, 2] - (plane[0] * xyz[:, 0] + plane[1] * xyz[:, 1] + plane[2])
    return height <= ground_threshold(xyz, sensor_z, cfg), plane


def ground_threshold(xyz: np.ndarray, sensor_z: float, cfg: DetectorConfig) -> np.ndarray:
    """Per point, the height above the plane below which it is ground, m.

    A ray descending with slope s = (sensor z - z) / r that hits the ground at all would have gone on to
    r + dz / s: near the horizon (far rings) a car's bumper only `ground_range_margin` short of the
    ray's ground point is just s x margin above the plane (0.1 m at 64 m for the -1.6 deg ring), inside
    the usual height band. So the band is `ground_height` (steep rays) shrinking to s x margin (grazing
    rays), never below `min_ground_height` (plane and range noise). Beyond `far_range` (the lowest
    rings meet the ground 55-70 m out) the bottom of a car's back is hit ~1 m short of the ring's
    ground point, only 1-3 cm up: there the margin is `far_range_margin` (0.017 m at 64 m) and the
    floor `far_min_ground_height` (the simulator's far ground returns scatter by < 0.55 m in range).
    """
    if cfg.ground_range_margin <= 0 or sensor_z <= 0:
        return np.full(len(xyz), cfg.ground_height)
    r = np.maximum(np.hypot(xyz[:, 0], xyz[:, 1]), 1e-6)
    slope = np.maximum(sensor_z - xyz[:, 2], 0.0) / r
    near = np.clip(slope * cfg.ground_range_margin, cfg.min_ground_height, cfg.ground_height)
    far = np.clip(slope * cfg.far_range_margin, cfg.far_min_ground_height, cfg.ground_height)
    return np.where(r >= cfg.far_range, far, near)


def cluster(points: np.ndarray, mount: Extrinsics, cfg: DetectorConfig | None = None) -> Clusters:
    """Steps 1-4 of the module doc on one sweep's (N, 4) sensor-frame points."""
    cfg = cfg or DetectorConfig()
    xyz = to_body(points, mount)
    keep = (np.hypot(xyz[:, 0], xyz[:, 1]) <= cfg.max_range) & ~(
        (np.abs(xyz[:, 0]) <= 0.5 * cfg.ego_length + 0.3) & (np.abs(xyz[:, 1]) <= 0.5 * cfg.ego_width + 0.3)
    )
    xyz = xyz[keep]
    ground, plane = fit_ground(xyz, cfg, mount.z)
    obs = xyz[~ground]
    obs[:, 2] -= plane[0] * obs[:, 0] + plane[1] * obs[:, 1] + plane[2]
    n = math.ceil(2 * cfg.max_range / cfg.cell) + 1

    def cells(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ix = np.clip(((p[:, 0] + cfg.max_range) / cfg.cell).astype(np.int64), 0, n - 1)
        iy = np.clip(((p[:, 1] + cfg.max_range) / cfg.cell).astype(np.int64), 0, n - 1)
        return ix, iy

    tall = obs[obs[:, 2] > cfg.max_height]
    obs = obs[obs[:, 2] <= cfg.max_obstacle_z]
    if len(obs) == 0:
        return Clusters(obs, np.zeros(0, dtype=np.int64), plane, int(ground.sum()))
    ix, iy = cells(obs)
    grid = np.zeros((n, n), dtype=bool)
    grid[ix, iy] = True
    # Far cells dilated by `link` first: a dropped return or a sparse far ring must not split an object,
    # while close by (dense returns) neighbouring pedestrians stay apart.
    eight = np.ones((3, 3), dtype=bool)
    joined = grid
    if cfg.link > 0:
        joined = ndimage.binary_dilation(grid, structure=eight, iterations=cfg.link)
        if cfg.link_range > 0:
            centres = (np.arange(n) + 0.5) * cfg.cell - cfg.max_range
            joined = grid | (joined & (np.hypot(centres[:, None], centres[None, :]) >= cfg.link_range))
    labels, k = ndimage.label(joined, structure=eight)
    cid = labels[ix, iy].astype(np.int64) - 1
    # Clusters under something taller than max_height (buildings, poles) are not objects.
    tx, ty = cells(tall)
    tall_label = labels[tx, ty]
    is_tall = np.zeros(k, dtype=bool)
    is_tall[tall_label[tall_label > 0] - 1] = True
    count = np.bincount(cid, minlength=k)
    big = np.full(k, -np.inf)
    small = np.full(k, np.inf)
    xmax, xmin, ymax, ymin = big.copy(), small.copy(), big.copy(), small.copy()
    np.maximum.at(xmax, cid, obs[:, 0])
    np.minimum.at(xmin, cid, obs[:, 0])
    np.maximum.at(ymax, cid, obs[:, 1])
    np.minimum.at(ymin, cid, obs[:, 1])
    # Axis-aligned extent bounds the rotated one from above by sqrt(2): a cheap, safe pre-filter.
    extent = np.hypot(xmax - xmin, ymax - ymin)
    ok = (count >= cfg.min_points) & (extent <= cfg.max_extent * math.sqrt(2)) & ~is_tall
    remap = np.full(k, -1, dtype=np.int64)
    remap[ok] = np.arange(int(ok.sum()))
    return Clusters(obs, remap[cid], plane, int(ground.sum()))


def lshape(x: np.ndarray, y: np.ndarray, cid: np.ndarray, k: int, cfg: DetectorConfig):
    """Best rectangle per cluster (closeness criterion): centre x, y, heading, extents along e1, e2."""
    theta = np.deg2rad(np.arange(0.0, 90.0, cfg.angle_step_deg))
    order = np.argsort(cid, kind="stable")
    x, y, cid = x[order], y[order], cid[order]
    starts = np.searchsorted(cid, np.arange(k))
    c, s = np.cos(theta), np.sin(theta)
    c1 = x[:, None] * c + y[:, None] * s
    c2 = -x[:, None] * s + y[:, None] * c
    c1min, c1max = np.minimum.reduceat(c1, starts), np.maximum.reduceat(c1, starts)
    c2min, c2max = np.minimum.reduceat(c2, starts), np.maximum.reduceat(c2, starts)
    d1 = np.minimum(c1max[cid] - c1, c1 - c1min[cid])
    d2 = np.minimum(c2max[cid] - c2, c2 - c2min[cid])
    score = np.add.reduceat(1.0 / np.maximum(np.minimum(d1, d2), cfg.closeness_d0), starts)
    best = np.argmax(score, axis=1)
    r = np.arange(k)
    a0, a1 = c1min[r, best], c1max[r, best]
    b0, b1 = c2min[r, best], c2max[r, best]
    th = theta[best]
    m1, m2 = 0.5 * (a0 + a1), 0.5 * (b0 + b1)
    cx = m1 * np.cos(th) - m2 * np.sin(th)
    cy = m1 * np.sin(th) + m2 * np.cos(th)
    return cx, cy, th, a1 - a0, b1 - b0


def split_walkers(xyz: np.ndarray, cid: np.ndarray, k: int, gap: float = 0.15) -> tuple[np.ndarray, int]:
    """Split clusters that are two people side by side: 0.9-2.6 m long, <= 1 m wide, >= 1.2 m tall, with an
    empty stretch of at least `gap` m along their principal axis leaving >= 0.2 m either side.

    The BEV grid joins objects closer than its link distance, and pedestrians walk in pairs; a pair would
    otherwise become one 'cyclist'. Loops only over the (few) candidate clusters.
    """
    count = np.bincount(cid, minlength=k)
    zmax = np.full(k, -np.inf)
    np.maximum.at(zmax, cid, xyz[:, 2])
    cid = cid.copy()
    for c in np.flatnonzero((count >= 6) & (zmax >= 1.2)):
        idx = np.flatnonzero(cid == c)
        p = xyz[idx, :2] - xyz[idx, :2].mean(axis=0)
        _, vec = np.linalg.eigh(p.T @ p)
        u, v = p @ vec[:, 1], p @ vec[:, 0]
        span = u.max() - u.min()
        if not (0.9 <= span <= 2.6 and v.max() - v.min() <= 1.0):
            continue
        us = np.sort(u)
        gaps = np.diff(us)
        j = int(np.argmax(gaps))
        if gaps[j] < gap or us[j] - us[0] < 0.2 or us[-1] - us[j + 1] < 0.2:
            continue
        cut = 0.5 * (us[j] + us[j + 1])
        cid[idx[u > cut]] = k
        k += 1
    return cid, k


def split_crowds(
    xyz: np.ndarray, cid: np.ndarray, k: int, cell: float = 0.1, near: float = 30.0
) -> tuple[np.ndarray, int]:
    """Split clusters that are several people (or a person and a car) touching in the BEV grid.

    Candidates: clusters within `near` m (dense returns), >= 1.2 m long, whose top return is at
    least CROWD_TOP (taller than a car's roof; a car's cabin alone is one part). Their points
    above 1 m (upper bodies, a car's cabin) are labelled again on a finer `cell` grid without dilation;
    with two or more parts of >= 3 points, every point of the cluster goes to the nearest part (BEV).
    Loops over the few candidates. Limit: where no ring passes above ~1.6 m on the group (e.g. 15 m
    out with this LiDAR) the group is not split.
    """
    count = np.bincount(cid, minlength=k)
    zmax = np.full(k, -np.inf)
    np.maximum.at(zmax, cid, xyz[:, 2])
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    rmin = np.full(k, np.inf)
    np.minimum.at(rmin, cid, r)
    cid = cid.copy()
    for c in np.flatnonzero((count >= 10) & (zmax >= CROWD_TOP) & (rmin <= near)):
        idx = np.flatnonzero(cid == c)
        p = xyz[idx]
        if np.ptp(p[:, 0]) < 1.2 and np.ptp(p[:, 1]) < 1.2:
            continue
        up = p[:, 2] >= 1.0
        if up.sum() < 6:
            continue
        q = np.floor((p[up, :2] - p[up, :2].min(axis=0)) / cell).astype(np.int64)
        grid = np.zeros(tuple(q.max(axis=0) + 1), dtype=bool)
        grid[q[:, 0], q[:, 1]] = True
        labels, n = ndimage.label(grid, structure=np.ones((3, 3), dtype=bool))
        part = labels[q[:, 0], q[:, 1]] - 1
        sizes = np.bincount(part, minlength=n)
        big = np.flatnonzero(sizes >= 3)
        if len(big) < 2:
            continue
        centres = np.stack([p[up][part == j, :2].mean(axis=0) for j in big])
        nearest = np.argmin(np.hypot(*(p[:, None, :2] - centres[None]).transpose(2, 0, 1)), axis=1)
        cid[idx[nearest > 0]] = k + nearest[nearest > 0] - 1
        k += len(big) - 1
    return cid, k


def classify(
    length: np.ndarray,
    width: np.ndarray,
    height: np.ndarray,
    top: np.ndarray | None = None,
    gap: np.ndarray | float | None = None,
) -> np.ndarray:
    """Class per box from its size (length >= width), m: 'vehicle', 'pedestrian', 'cyclist' or ''.

    `height` is the highest return; `top` (default: `height`) the highest the object can be without
    the next channel up having hit it: far away the rings are sparse, and a car 50 m out may show a
    single ring at 0.5 m. `gap`: the spacing of neighbouring azimuth columns at the object, m (the
    points of a face span its width less up to one column; None: unknown, no end-on rider test).
    """
    top = height if top is None else np.maximum(top, height)
    out = np.full(len(length), "", dtype=object)
    # An adult (>= PED_MIN_TOP tall) would have been hit by the next ring up: a small cluster that ring
    # passed over is lower than a person, i.e. the visible corner or back of a car (far away, one ring).
    ped = (length <= 1.2) & (width <= 1.0) & (top >= PED_MIN_TOP) & (height <= 2.2)
    # A rider seen end-on: an upright back wider than a person's (a bicycle's handlebar width, CYCLIST_BACK)
    # and without depth, whose top return stays below a standing adult's head.
    g = np.full(len(length), np.inf) if gap is None else np.asarray(gap, dtype=float)
    rider = (
        (length + g >= CYCLIST_BACK)
        & (g <= RIDER_GAP)
        & (length <= 0.8)
        & (width <= 0.45)
        & (height >= 1.2)
        & (height < RIDER_TOP)
        & (top >= 1.55)
    )
    ped &= ~rider
    # A thin face 1.2-2.2 m long is a vehicle's front or back far more often than a bicycle's side.
    # A rider's head is above a car's roof: a car's back with a bit of its side is not a cyclist.
    cyc = ~ped & (length <= 2.2) & (width >= 0.3) & (width <= 1.0) & (height >= 1.55) & (height <= 2.2)
    cyc |= rider
    part = (top < PED_MIN_TOP) & (length >= VEHICLE_PART)
    veh = ~ped & ~cyc & (top >= 0.8) & (height <= 3.2) & ((length >= 1.2) | (width >= 1.0) | part)
    out[ped], out[cyc], out[veh] = "pedestrian", "cyclist", "vehicle"
    return out


def detect(
    points: np.ndarray,
    mount: Extrinsics,
    cfg: DetectorConfig | None = None,
    vertical_resolution: float = 0.0225,
    azimuth_resolution: float = 2 * math.pi / 1600,
) -> list[DetectedObject]:
    """Oriented boxes (body frame) of the objects in one sweep's (N, 4) sensor-frame points.

    `vertical_resolution` is the angle between neighbouring channels, rad (default: 40 deg over 32
    channels); `azimuth_resolution` between neighbouring columns (default: 1600 per rotation).
    """
    cfg = cfg or DetectorConfig()
    if cfg.kind == "learned":
        return learned(cfg).detect(points, mount, cfg.max_range)
    if cfg.kind == "refined":
        return refined(cfg).detect(points, mount, cfg, vertical_resolution, azimuth_resolution)
    return classical(points, mount, cfg, vertical_resolution, azimuth_resolution)[0]


def classical(
    points: np.ndarray,
    mount: Extrinsics,
    cfg: DetectorConfig,
    vertical_resolution: float = 0.0225,
    azimuth_resolution: float = 2 * math.pi / 1600,
    proposals: bool = False,
) -> tuple[list[DetectedObject], Clusters]:
    """Steps 1-7 of the module doc: the classical detections and the clustered obstacle points they came
    from (the refining network of :mod:`services.perception.refine` crops its inputs from those).
    `proposals`: also the vehicle-sized clusters dropped as "floating" (a roof line over a nearer object:
    the car behind it, or the car's own roof seen apart from its back), with confidence 0, after the
    others and only where they overlap none of them (the refiner tells which they are)."""
    cl = cluster(points, mount, cfg)
    m = cl.cluster >= 0
    if not m.any():
        return [], cl
    xyz, cid = cl.xyz[m], cl.cluster[m]
    cid, k = split_walkers(xyz, cid, int(cid.max()) + 1)
    cid, k = split_crowds(xyz, cid, k)
    cx, cy, th, e1, e2 = lshape(xyz[:, 0], xyz[:, 1], cid, k, cfg)
    count = np.bincount(cid, minlength=k)
    zmax = np.full(k, -np.inf)
    np.maximum.at(zmax, cid, xyz[:, 2])
    rmin = np.full(k, np.inf)
    np.minimum.at(rmin, cid, np.hypot(xyz[:, 0], xyz[:, 1]))
    top = zmax + rmin * math.tan(vertical_resolution)  # where the next channel up passes
    zmin = np.full(k, np.inf)
    np.minimum.at(zmin, cid, xyz[:, 2])
    floating = zmin - rmin * math.tan(vertical_resolution) > cfg.max_floor  # the next channel down saw nothing
    mx = np.bincount(cid, weights=xyz[:, 0], minlength=k) / np.maximum(count, 1)
    my = np.bincount(cid, weights=xyz[:, 1], minlength=k) / np.maximum(count, 1)
    swap = e2 > e1
    length, width = np.where(swap, e2, e1), np.where(swap, e1, e2)
    yaw = np.where(swap, th + 0.5 * math.pi, th)
    kind = classify(length, width, zmax, top, rmin * azimuth_resolution)
    # Road vehicles are at most ~2.6 m wide: a wider rectangle is a building's corner (its upper part
    # above the rings that reach it far away) or several objects in one cluster.
    keep = (kind != "") & (length <= cfg.max_extent) & ((kind != "vehicle") | (width <= cfg.max_vehicle_width))
    out, floaters = [], []
    for i in np.flatnonzero(keep):
        kd = str(kind[i])
        L, W, x, y, h = float(length[i]), float(width[i]), float(cx[i]), float(cy[i]), float(zmax[i])
        yw0 = float(yaw[i])
        if kd == "vehicle" and floating[i] and not proposals:
            continue  # a roof line seen apart from its car's back (or an overhang): not an object of its own
        seen = (L, W)
        if kd == "vehicle":
            # Both visible edges short (a back and a bit of a side, or one face): the edge nearer the
            # prior width is the back or front, and the heading runs across it.
            w0 = PRIOR["vehicle"][1]
            back = L - w0 <= SIDE_MARGIN and abs(L - w0) < abs(W - w0)
            if back:
                L, W, yw0 = W, L, yw0 + 0.5 * math.pi
            # A side seen alone is cut short by an occluder at either end: grown about its middle.
            x, y, L, W = _grow(x, y, yw0, L, W, *PRIOR["vehicle"], middle=not back and W < SINGLE_FACE)
            h = max(h, min(1.5, float(top[i])))
        elif kd == "cyclist":
            # End-on (only the rider's back seen): the heading runs across it and the box grows away.
            if PRIOR["cyclist"][1] + 0.2 >= L and abs(L - PRIOR["cyclist"][1]) < abs(W - PRIOR["cyclist"][1]):
                L, W, yw0 = W, L, yw0 + 0.5 * math.pi
            x, y, L, W = _grow(x, y, yw0, L, W, *PRIOR["cyclist"])
        elif kd == "pedestrian":
            # Only the near side is seen: the centre lies half a body behind the points' centroid.
            r = max(math.hypot(mx[i], my[i]), 1e-6)
            depth = 0.5 * PRIOR["pedestrian"][1] - 0.05
            x, y = mx[i] + depth * mx[i] / r, my[i] + depth * my[i] / r
            L, W = max(L, PRIOR["pedestrian"][0]), max(W, PRIOR["pedestrian"][1])
        if math.hypot(x, y) > cfg.max_range:
            continue  # grown beyond the range scored and tracked (its near face was just inside)
        conf = confidence(kd, int(count[i]), seen[0], seen[1])
        yw = (yw0 + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        float_kd = kd == "vehicle" and floating[i]
        (floaters if float_kd else out).append(
            DetectedObject(
                kind=kd,
                confidence=0.0 if float_kd else conf,
                x=x,
                y=y,
                z=0.5 * h,
                yaw=yw,
                length=L,
                width=W,
                height=h,
                points=int(count[i]),
            )
        )
    kept = _suppress(out)
    boxes = [(d.x, d.y, d.yaw, d.length, d.width) for d in kept]
    return kept + [
        f
        for f in _suppress(floaters)
        if not any(bev_iou((f.x, f.y, f.yaw, f.length, f.width), b) > 0.0 or inside(f.x, f.y, b) for b in boxes)
    ], cl


def confidence(kind: str, points: int, length: float, width: float) -> float:
    """Score of a detection from its returns and how much of its box was seen (`length` >= `width`:
    the visible extent, m): 1 - exp(-n / n0) for the points; a vehicle box grown from a short visible
    piece is placed by the prior more than by the data, so it is scaled by the seen share of the prior's
    outline (between VISIBLE_FLOOR and 1). AP ranks by this score: well-seen boxes first."""
    conf = 1.0 - math.exp(-points / N0[kind])
    if kind == "vehicle":
        L0, W0 = PRIOR["vehicle"]
        seen = (min(length, L0) + min(width, W0)) / (L0 + W0)
        conf *= VISIBLE_FLOOR + (1.0 - VISIBLE_FLOOR) * seen
    return conf


FRAGMENT_POINTS = 10
"""A non-vehicle detection with at most this many points whose centre lies in a vehicle's box is a fragment of it."""

VISIBLE_FLOOR = 0.5
"""Confidence factor of a vehicle box seen as a point (see :func:`confidence`)."""


def _suppress(dets: list[DetectedObject]) -> list[DetectedObject]:
    """Drop duplicate fragments (a roof line behind a car's back, a split side): NMS per class by points,
    and small non-vehicle fragments (<= FRAGMENT_POINTS points) whose centre lies in the box of a vehicle
    (or, for a pedestrian, of a cyclist with more points)."""
    out: list[DetectedObject] = []
    for kind in ("vehicle", "pedestrian", "cyclist"):
        same = [d for d in dets if d.kind == kind]
        boxes = [(d.x, d.y, d.yaw, d.length, d.width) for d in same]
        out += [same[i] for i in suppress(boxes, [float(d.points) for d in same])]
    hosts = [((d.x, d.y, d.yaw, d.length, d.width), d.kind, d.points) for d in out if d.kind != "pedestrian"]
    return [
        d
        for d in out
        if d.kind == "vehicle"
        or d.points > FRAGMENT_POINTS
        or not any(k != d.kind and (k == "vehicle" or n > d.points) and inside(d.x, d.y, b) for b, k, n in hosts)
    ]


def _grow(
    x: float, y: float, yaw: float, L: float, W: float, L0: float, W0: float, middle: bool = False
) -> tuple[float, float, float, float]:
    """Grow a partly seen box to at least (L0, W0), moving its centre away from the sensor (origin);
    `middle`: the length grows about the centre (which end is hidden is unknown)."""
    c, s = math.cos(yaw), math.sin(yaw)
    along, across = x * c + y * s, -x * s + y * c  # centre in the box axes, seen from the origin
    if L < L0:
        along += 0.0 if middle else math.copysign(0.5 * (L0 - L), along)
        L = L0
    if W < W0:
        across += math.copysign(0.5 * (W0 - W), across)
        W = W0
    return along * c - across * s, along * s + across * c, L, W
