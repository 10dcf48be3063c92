"""A rotating multi-channel LiDAR, ray-cast against the world's boxes and the ground (vectorised numpy).

The sensor (CARLA's ray-cast LiDAR defaults: 32 channels from -30 deg to +10 deg elevation, 10 Hz, 360 deg;
here 1600 azimuth columns, so 51 200 rays per sweep, and 70 m range) sits at its `mount` in the ego's body
frame. One :meth:`Lidar.scan` casts every ray of a full rotation against

* the actors' oriented 3D boxes (vehicles, pedestrians: upright boxes standing on the ground),
* the map's static roadside boxes (:mod:`services.simulator.world.buildings`: buildings and poles),
* the ground plane z = 0,

and keeps the nearest hit per ray. Ray/box intersection is the slab method (Kay & Kajiya 1986; Williams
et al. 2005) in each box's own frame. To stay within budget (<= 30 ms per sweep with 50 actors), a box is
only tested against the rays that can reach it: the azimuth interval its footprint spans (from its four
corners) times the channels whose elevation falls between the angles to its top and bottom edges. Those
(ray, box) pairs are built with one `repeat`, tested at once, and reduced per ray with `minimum.at`.

Returns: range noise (Gaussian, `range_noise` m), random dropout (`dropout` of the returns), intensity =
reflectivity x |cos(incidence)| x exp(-attenuation x range) in [0, 1] (CARLA's attenuation model with a
Lambertian term). The ego's own box is not cast against (a real sensor masks its own returns).

Points are in the sensor frame (x forward, y left, z up) at the sweep's end: the whole rotation is cast
against one world instant (no motion distortion; schemas/FRAMES.md). Per-point labels (which actor, static
or ground) come back beside the points for scoring and training sets; they never go on the agent's channel.
The noise generator is the sensor's own (seeded), so scanning never perturbs the World's random stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from schemas.perception import Extrinsics, LidarSweep, encode_points
from services.simulator.world.buildings import StaticBoxes

GROUND = -1
"""Label of ground returns."""
STATIC = -2
"""Label of returns on buildings and poles."""

REFLECTIVITY = {"vehicle": 0.7, "pedestrian": 0.45, "cyclist": 0.5, "static": 0.35, "ground": 0.25}


@dataclass(frozen=True)
class LidarConfig:
    """Sensor parameters (SI units; angles in degrees where named so)."""

    channels: int = 32
    upper_fov_deg: float = 10.0
    lower_fov_deg: float = -30.0
    columns: int = 1600
    rate_hz: float = 10.0
    max_range: float = 70.0
    min_range: float = 0.5
    range_noise: float = 0.02  # m, 1 sigma
    dropout: float = 0.05  # fraction of returns lost
    attenuation: float = 0.004  # 1/m
    mount: Extrinsics = field(default_factory=lambda: Extrinsics(x=0.0, y=0.0, z=1.9))

    def validate(self) -> None:
        if self.channels < 1 or self.columns < 4:
            raise ValueError("lidar needs >= 1 channel and >= 4 columns")
        if not -90.0 <= self.lower_fov_deg <= self.upper_fov_deg <= 90.0:
            raise ValueError("lidar fov: need -90 <= lower_fov_deg <= upper_fov_deg <= 90")
        if not 0.0 <= self.min_range < self.max_range:
            raise ValueError("lidar range: need 0 <= min_range < max_range")
        if self.rate_hz <= 0 or self.range_noise < 0 or not 0.0 <= self.dropout < 1.0 or self.attenuation < 0:
            raise ValueError("lidar: rate_hz > 0, range_noise >= 0, 0 <= dropout < 1, attenuation >= 0")
        if self.mount.z <= 0.0:
            raise ValueError("lidar mount z must be above the ground")
        if self.mount.roll != 0.0 or self.mount.pitch != 0.0:
            raise ValueError("lidar mount: only a yaw is supported (roll = pitch = 0)")

    @property
    def period(self) -> float:
        """Seconds per rotation."""
        return 1.0 / self.rate_hz

    @property
    def rays(self) -> int:
        return self.channels * self.columns


@dataclass(frozen=True)
class Boxes:
    """Upright boxes on the ground in the map frame, with a label and a reflectivity each."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    length: np.ndarray
    width: np.ndarray
    height: np.ndarray
    label: np.ndarray  # int: actor index (>= 0) or STATIC
    reflectivity: np.ndarray

    @property
    def n(self) -> int:
        return len(self.x)

    @staticmethod
    def empty() -> Boxes:
        z = np.zeros(0)
        return Boxes(z, z, z, z, z, z, np.zeros(0, dtype=np.int64), z)

    @staticmethod
    def concat(parts: list[Boxes]) -> Boxes:
        parts = [p for p in parts if p.n]
        if not parts:
            return Boxes.empty()
        return Boxes(*(np.concatenate([getattr(p, f) for p in parts]) for f in Boxes.__dataclass_fields__))


@dataclass
class Scan:
    """One sweep's returns in the sensor frame, with per-point ground-truth labels."""

    points: np.ndarray  # (N, 4) float32: x, y, z (m, sensor frame), intensity (0..1)
    label: np.ndarray  # (N,) int32: actor index, GROUND or STATIC
    ring: np.ndarray  # (N,) int16: channel of each point (0 = lowest)
    ids: list[str] = field(default_factory=list)  # actor id of each label >= 0
    kinds: list[str] = field(default_factory=list)  # actor kind of each label >= 0

    @property
    def count(self) -> int:
        return len(self.points)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class Lidar:
    """The sensor: precomputed ray directions, the map's static boxes, its own noise generator."""

    def __init__(self, config: LidarConfig | None = None, statics: StaticBoxes | None = None, seed: int = 0) -> None:
        self.config = config or LidarConfig()
        self.config.validate()
        c = self.config
        self.elevation = np.deg2rad(np.linspace(c.lower_fov_deg, c.upper_fov_deg, c.channels))
        self.d_az = 2.0 * math.pi / c.columns
        self.azimuth = np.arange(c.columns) * self.d_az
        ce, se = np.cos(self.elevation), np.sin(self.elevation)
        self.dx = (ce[:, None] * np.cos(self.azimuth)[None, :]).ravel()
        self.dy = (ce[:, None] * np.sin(self.azimuth)[None, :]).ravel()
        self.dz = np.repeat(se, c.columns)
        self.ring_of_ray = np.repeat(np.arange(c.channels, dtype=np.int16), c.columns)
        # Ground range per ray (flat ground z = 0, sensor at mount.z): inf for rays at or above the horizon.
        with np.errstate(divide="ignore"):
            tg = np.where(self.dz < -1e-9, -c.mount.z / self.dz, np.inf)
        self.t_ground = tg
        self.statics = statics
        self.rng = np.random.default_rng(seed)

    # --- geometry --------------------------------------------------------------------------------

    def sensor_pose(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """Map-frame (x, y, yaw) of the sensor for the ego body pose (x, y, yaw)."""
        m = self.config.mount
        c, s = math.cos(yaw), math.sin(yaw)
        return x + c * m.x - s * m.y, y + s * m.x + c * m.y, yaw + m.yaw

    def cast(
        self, pose: tuple[float, float, float], boxes: Boxes
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Noise-free nearest hit per ray for the body pose: range t (inf: none), label, |cos(incidence)|, reflectivity."""
        cfg = self.config
        sx, sy, syaw = self.sensor_pose(*pose)
        sz = cfg.mount.z
        t = self.t_ground.copy()
        label = np.full(cfg.rays, GROUND, dtype=np.int64)
        cosi = np.abs(self.dz).copy()
        refl = np.full(cfg.rays, REFLECTIVITY["ground"])
        if boxes.n:
            self._cast_boxes(boxes, sx, sy, syaw, sz, t, label, cosi, refl)
        return t, label, cosi, refl

    def _cast_boxes(self, b: Boxes, sx, sy, syaw, sz, t, label, cosi, refl) -> None:
        cfg = self.config
        # Boxes in the sensor frame; keep those within range.
        cs, ss = math.cos(syaw), math.sin(syaw)
        rx, ry = b.x - sx, b.y - sy
        cx, cy = cs * rx + ss * ry, -ss * rx + cs * ry
        yaw = b.yaw - syaw
        hl, hw = 0.5 * b.length, 0.5 * b.width
        near = np.hypot(cx, cy) - np.hypot(hl, hw) <= cfg.max_range
        if not near.any():
            return
        idx = np.flatnonzero(near)
        cx, cy, yaw, hl, hw, h = cx[idx], cy[idx], yaw[idx], hl[idx], hw[idx], b.height[idx]
        cb, sb = np.cos(yaw), np.sin(yaw)
        # The sensor origin in each box's frame.
        ox, oy = -(cb * cx + sb * cy), -(-sb * cx + cb * cy)
        oz = np.full_like(cx, sz) - 0.5 * h  # sensor height above the box's mid-height
        hz = 0.5 * h
        # Horizontal distance to the footprint (0 inside) and to its far corner.
        ddx, ddy = np.maximum(np.abs(ox) - hl, 0.0), np.maximum(np.abs(oy) - hw, 0.0)
        dmin = np.hypot(ddx, ddy)
        inside = dmin <= 1e-6
        # Azimuth interval from the four corners.
        kx = np.array([1.0, 1.0, -1.0, -1.0])
        ky = np.array([1.0, -1.0, 1.0, -1.0])
        px = cx[:, None] + cb[:, None] * (kx * hl[:, None]) - sb[:, None] * (ky * hw[:, None])
        py = cy[:, None] + sb[:, None] * (kx * hl[:, None]) + cb[:, None] * (ky * hw[:, None])
        dmax = np.hypot(px, py).max(axis=1)
        ac = np.arctan2(cy, cx)
        rel = _wrap(np.arctan2(py, px) - ac[:, None])
        lo, hi = ac + rel.min(axis=1), ac + rel.max(axis=1)
        c0 = np.ceil(lo / self.d_az).astype(np.int64)
        ncol = np.floor(hi / self.d_az).astype(np.int64) - c0 + 1
        ncol = np.where(inside, cfg.columns, np.clip(ncol, 0, cfg.columns))
        c0 = np.where(inside, 0, c0)
        # Channel interval from the elevations of the box's top and bottom edges.
        ztop, zbot = h - sz, -sz
        dmin_safe = np.maximum(dmin, 1e-6)
        el_hi = np.arctan2(ztop, np.where(ztop > 0, dmin_safe, dmax))
        el_lo = np.arctan2(zbot, np.where(zbot < 0, dmin_safe, dmax))
        k0 = np.searchsorted(self.elevation, el_lo - 1e-9, side="left")
        k1 = np.searchsorted(self.elevation, el_hi + 1e-9, side="right")
        nch = np.where(inside, cfg.channels, np.maximum(k1 - k0, 0))
        k0 = np.where(inside, 0, k0)
        counts = ncol * nch
        total = int(counts.sum())
        if total == 0:
            return
        pb = np.repeat(np.arange(len(idx)), counts)
        local = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        nc = ncol[pb]
        col = (c0[pb] + local % nc) % cfg.columns
        ray = (k0[pb] + local // nc) * cfg.columns + col
        # Slab test in the box frame.
        dx, dy, dz = self.dx[ray], self.dy[ray], self.dz[ray]
        cbp, sbp = cb[pb], sb[pb]
        lx, ly = cbp * dx + sbp * dy, -sbp * dx + cbp * dy
        with np.errstate(divide="ignore", invalid="ignore"):
            tn, tf, axis = _slabs(((ox[pb], lx, hl[pb]), (oy[pb], ly, hw[pb]), (oz[pb], dz, hz[pb])))
        hit = (tn <= tf) & (tn > 0.0)
        if not hit.any():
            return
        ray, tn, pb, axis = ray[hit], tn[hit], pb[hit], axis[hit]
        comp = np.stack((lx[hit], ly[hit], dz[hit]))
        best = np.full(cfg.rays, np.inf)
        np.minimum.at(best, ray, tn)
        win = (tn == best[ray]) & (tn < t[ray])
        r = ray[win]
        t[r] = tn[win]
        label[r] = b.label[idx[pb[win]]]
        cosi[r] = np.abs(comp[axis[win], np.flatnonzero(win)])
        refl[r] = b.reflectivity[idx[pb[win]]]

    # --- sweeps ----------------------------------------------------------------------------------

    def scan(self, pose: tuple[float, float, float], actors: Boxes, ids=(), kinds=()) -> Scan:
        """A full sweep from the ego body pose (x, y, yaw) among `actors` and the map's statics."""
        cfg = self.config
        parts = [actors]
        if self.statics is not None and self.statics.n:
            sx, sy, _ = self.sensor_pose(*pose)
            k = self.statics.within(sx, sy, cfg.max_range)
            st = self.statics
            parts.append(
                Boxes(
                    st.x[k],
                    st.y[k],
                    st.yaw[k],
                    st.length[k],
                    st.width[k],
                    st.height[k],
                    np.full(len(k), STATIC, dtype=np.int64),
                    np.full(len(k), REFLECTIVITY["static"]),
                )
            )
        t, label, cosi, refl = self.cast(pose, Boxes.concat(parts))
        keep = np.flatnonzero((t >= cfg.min_range) & (t <= cfg.max_range))
        if cfg.dropout > 0:
            keep = keep[self.rng.random(len(keep)) >= cfg.dropout]
        r = t[keep]
        if cfg.range_noise > 0:
            r = np.maximum(r + self.rng.normal(0.0, cfg.range_noise, len(keep)), 0.0)
        inten = np.clip(refl[keep] * cosi[keep] * np.exp(-cfg.attenuation * r), 0.0, 1.0)
        pts = np.empty((len(keep), 4), dtype=np.float32)
        pts[:, 0] = self.dx[keep] * r
        pts[:, 1] = self.dy[keep] * r
        pts[:, 2] = self.dz[keep] * r
        pts[:, 3] = inten
        return Scan(pts, label[keep].astype(np.int32), self.ring_of_ray[keep], list(ids), list(kinds))

    def scan_world(self, world) -> Scan:
        """A sweep of a :class:`~services.simulator.world.World` at its current tick (ego excluded)."""
        boxes, ids, kinds = actor_boxes(world)
        x, y = world.ego.centre
        return self.scan((x, y, world.ego.state.yaw), boxes, ids, kinds)

    def sweep_message(self, scan: Scan, *, session: str, tick: int, stamp_end: float, sensor: str = "lidar_top"):
        """The wire LidarSweep of a scan that ended at `stamp_end` (no labels: they are ground truth)."""
        c = self.config
        return LidarSweep(
            session=session,
            tick=tick,
            sensor=sensor,
            stamp_start=round(stamp_end - c.period, 9),
            stamp_end=stamp_end,
            extrinsics=c.mount,
            channels=c.channels,
            lower_fov=math.radians(c.lower_fov_deg),
            upper_fov=math.radians(c.upper_fov_deg),
            columns=c.columns,
            max_range=c.max_range,
            count=scan.count,
            points=encode_points(scan.points),
        )


def _slabs(axes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entry and exit ray parameters of the slab intersection, and the axis of the entry face."""
    tmins, tmaxs = [], []
    for o, d, h in axes:
        inv = 1.0 / d
        t1, t2 = (-h - o) * inv, (h - o) * inv
        # d == 0: the ray is parallel to the slab; inside it (|o| < h) the slab is (-inf, inf), else empty.
        par = d == 0.0
        if par.any():
            ins = np.abs(o) < h
            t1 = np.where(par, np.where(ins, -np.inf, np.inf), t1)
            t2 = np.where(par, np.where(ins, np.inf, -np.inf), t2)
        tmins.append(np.minimum(t1, t2))
        tmaxs.append(np.maximum(t1, t2))
    tmin = np.stack(tmins)
    axis = np.argmax(tmin, axis=0)
    tn = np.take_along_axis(tmin, axis[None], axis=0)[0]
    tf = np.minimum(np.minimum(tmaxs[0], tmaxs[1]), tmaxs[2])
    return tn, tf, axis


def actor_boxes(world) -> tuple[Boxes, list[str], list[str]]:
    """The World's NPC vehicles (cyclists among them) and pedestrians as Boxes (labels 0..n-1), ids and kinds."""
    tr, pd = world.traffic, world.peds
    nv, npd = tr.n, pd.n
    bike = np.asarray(tr.cyclist, dtype=bool)
    boxes = Boxes(
        x=np.concatenate((tr.x, pd.x)).astype(float),
        y=np.concatenate((tr.y, pd.y)).astype(float),
        yaw=np.concatenate((tr.yaw, pd.yaw)).astype(float),
        length=np.concatenate((tr.length, pd.length)).astype(float),
        width=np.concatenate((tr.width, pd.width)).astype(float),
        height=np.concatenate((tr.height, pd.height)).astype(float),
        label=np.arange(nv + npd, dtype=np.int64),
        reflectivity=np.concatenate(
            (
                np.where(bike, REFLECTIVITY["cyclist"], REFLECTIVITY["vehicle"]),
                np.full(npd, REFLECTIVITY["pedestrian"]),
            )
        ),
    )
    kinds = ["cyclist" if b else "vehicle" for b in bike] + ["pedestrian"] * npd
    return boxes, list(tr.ids) + list(pd.ids), kinds
