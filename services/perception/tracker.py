"""Multi-object tracker: a Kalman filter per object, Hungarian association with gating, track lifecycle.

Gives each detected object the paper's moving-obstacle state S_mo = [x, y, psi, v, a] (section III-C:
"we apply the KF to track and predict velocity v_mo, acceleration a_mo of the moving obstacles"):

* **Model**: `filterpy.kalman.KalmanFilter` per track on the constant-acceleration state
  [x, y, vx, vy, ax, ay] (map frame), process noise the discrete white-noise jerk model
  (`Q_discrete_white_noise`, order 3, per-class jerk spectral density), measurement [x, y] of the box
  centre with a per-class noise. Heading and speed come out of the velocity, so the L-shape fit's
  180-degree yaw ambiguity never enters the filter.
* **Frames**: detections arrive in the body frame and are moved into the map frame with the ego pose the
  caller passes (ground truth today, the localization estimate later: `pose` is an input).
* **Association**: the Mahalanobis distance d^2 = y^T S^-1 y of every (track, detection) pair (innovation
  y, covariance S = H P H^T + R), gated at chi^2_2(0.99) = 9.21 and a Euclidean cap per class, pairs of
  different classes (vehicle vs pedestrian/cyclist) forbidden; `scipy.optimize.linear_sum_assignment`
  picks the assignment of least total cost.
* **Lifecycle**: an unmatched detection (confidence >= `birth_confidence`) starts a tentative track; it is
  confirmed after `confirm_hits` hits and deleted after `tentative_misses` misses before that; a
  confirmed track coasts (predicted only) for up to `max_misses` sweeps and is then deleted. Ids are
  stable and never reused.
* **Cyclists seen end-on**: a bicycle from behind or ahead has a pedestrian's footprint, so the detector
  calls it a pedestrian; a confirmed pedestrian track faster than `cyclist_speed` (3 m/s; people walk
  below 2 m/s) becomes a cyclist for good, output at least `cyclist_length` long.
* **Output**: confirmed tracks (coasting included) with psi = atan2(vy, vx) and v = |(vx, vy)| when the
  object moves (v >= `moving_speed`), else the smoothed box heading; a = the acceleration along psi;
  the 5x5 covariance of [x, y, psi, v, a] is J P J^T with J the Jacobian of that map (first order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from schemas.perception import DetectedObject, TrackedObject

CHI2_2DOF_99 = 9.21
FORBIDDEN = 1e9


@dataclass(frozen=True)
class ClassModel:
    """Per-class filter parameters."""

    jerk: float  # process noise: jerk spectral density, (m/s^3)^2 s
    meas: float  # measurement noise of the box centre, m (1 sigma)
    v0: float  # initial velocity uncertainty, m/s (1 sigma)
    a0: float  # initial acceleration uncertainty, m/s^2
    gate: float  # Euclidean association cap, m


MODELS = {
    "vehicle": ClassModel(jerk=1.0, meas=0.3, v0=6.0, a0=2.0, gate=4.0),
    "pedestrian": ClassModel(jerk=1.0, meas=0.2, v0=1.5, a0=1.0, gate=1.5),
    "cyclist": ClassModel(jerk=2.0, meas=0.2, v0=4.0, a0=1.5, gate=2.5),
    "unknown": ClassModel(jerk=2.0, meas=0.3, v0=4.0, a0=1.5, gate=2.5),
}


@dataclass(frozen=True)
class TrackerConfig:
    confirm_hits: int = 3
    tentative_misses: int = 2
    max_misses: int = 5
    birth_confidence: float = 0.3
    moving_speed: float = 0.7  # m/s: below, psi comes from the box
    size_smoothing: float = 0.3  # EMA weight of a new box size
    max_dt: float = 1.0  # s: a longer gap resets the tracker
    cyclist_speed: float = 3.0  # m/s: a confirmed "pedestrian" track this fast is a cyclist (seen end-on)
    cyclist_length: float = 1.6  # m: the least length output for a cyclist (its wheelbase, hidden end-on)

    def validate(self) -> None:
        if self.confirm_hits < 1 or self.tentative_misses < 1 or self.max_misses < 0:
            raise ValueError("tracker: confirm_hits, tentative_misses >= 1 and max_misses >= 0")
        if not 0 < self.size_smoothing <= 1 or self.max_dt <= 0:
            raise ValueError("tracker: 0 < size_smoothing <= 1 and max_dt > 0")


def _class_group(kind: str) -> int:
    """Classes that may be associated: vehicles with vehicles, road users on foot or bike together."""
    return 0 if kind == "vehicle" else 1


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class Track:
    id: str
    kind: str
    kf: KalmanFilter
    born: float
    length: float
    width: float
    height: float
    z: float
    yaw_box: float  # smoothed box heading, map frame (modulo pi until the object moves)
    confidence: float
    hits: int = 1
    misses: int = 0
    confirmed: bool = False
    heading_known: bool = False


def _filter(x: float, y: float, model: ClassModel) -> KalmanFilter:
    kf = KalmanFilter(dim_x=6, dim_z=2)
    kf.x = np.array([x, y, 0.0, 0.0, 0.0, 0.0])
    kf.H = np.array([[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0]])
    kf.R = np.eye(2) * model.meas**2
    kf.P = np.diag([model.meas**2, model.meas**2, model.v0**2, model.v0**2, model.a0**2, model.a0**2])
    return kf


def _transition(dt: float) -> np.ndarray:
    f = np.eye(6)
    f[0, 2] = f[1, 3] = f[2, 4] = f[3, 5] = dt
    f[0, 4] = f[1, 5] = 0.5 * dt * dt
    return f


class Tracker:
    """Tracks objects over sweeps; :meth:`update` takes one sweep's detections and the ego pose."""

    def __init__(self, config: TrackerConfig | None = None, id_prefix: str = "trk-") -> None:
        self.config = config or TrackerConfig()
        self.config.validate()
        self.prefix = id_prefix
        self.tracks: list[Track] = []
        self.stamp: float | None = None
        self._next = 0

    def reset(self) -> None:
        self.tracks = []
        self.stamp = None

    # --- one sweep ---------------------------------------------------------------------------

    def update(
        self, detections: list[DetectedObject], pose: tuple[float, float, float], stamp: float
    ) -> list[TrackedObject]:
        """Predict to `stamp`, associate, update, manage; the confirmed tracks in the map frame."""
        cfg = self.config
        if self.stamp is not None and not 0.0 < stamp - self.stamp <= cfg.max_dt:
            self.reset()  # time went backwards or jumped: start over
        dt = 0.0 if self.stamp is None else stamp - self.stamp
        self.stamp = stamp
        ex, ey, eyaw = pose
        c, s = math.cos(eyaw), math.sin(eyaw)
        dets = [(ex + c * d.x - s * d.y, ey + s * d.x + c * d.y, _wrap(d.yaw + eyaw), d) for d in detections]
        if dt > 0:
            f = _transition(dt)
            for t in self.tracks:
                t.kf.F = f
                t.kf.Q = Q_discrete_white_noise(dim=3, dt=dt, var=MODELS[t.kind].jerk, block_size=2, order_by_dim=False)
                t.kf.predict()
        rows, cols = self._associate(dets)
        matched_t, matched_d = set(rows.tolist()), set(cols.tolist())
        for i, j in zip(rows, cols, strict=True):
            self._correct(self.tracks[i], dets[j])
        for i, t in enumerate(self.tracks):
            if i not in matched_t:
                t.misses += 1
        for j, (x, y, yaw, d) in enumerate(dets):
            if j not in matched_d and d.confidence >= cfg.birth_confidence:
                self._birth(x, y, yaw, d, stamp)
        self.tracks = [
            t
            for t in self.tracks
            if (t.confirmed and t.misses <= cfg.max_misses) or (not t.confirmed and t.misses < cfg.tentative_misses)
        ]
        return [self.output(t) for t in self.tracks if t.confirmed]

    def _associate(self, dets) -> tuple[np.ndarray, np.ndarray]:
        nt, nd = len(self.tracks), len(dets)
        if nt == 0 or nd == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        px = np.array([t.kf.x[0] for t in self.tracks])
        py = np.array([t.kf.x[1] for t in self.tracks])
        S = np.array([t.kf.P[:2, :2] + t.kf.R for t in self.tracks])  # H P H^T + R
        det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
        dx = np.array([d[0] for d in dets])[None, :] - px[:, None]
        dy = np.array([d[1] for d in dets])[None, :] - py[:, None]
        d2 = (S[:, 1, 1, None] * dx * dx - 2 * S[:, 0, 1, None] * dx * dy + S[:, 0, 0, None] * dy * dy) / det[:, None]
        gate = np.array([MODELS[t.kind].gate for t in self.tracks])[:, None]
        tg = np.array([_class_group(t.kind) for t in self.tracks])[:, None]
        dg = np.array([_class_group(d[3].kind) for d in dets])[None, :]
        ok = (d2 <= CHI2_2DOF_99) & (np.hypot(dx, dy) <= gate) & (tg == dg)
        cost = np.where(ok, d2, FORBIDDEN)
        r, c = linear_sum_assignment(cost)
        keep = ok[r, c]
        return r[keep], c[keep]

    def _correct(self, t: Track, det) -> None:
        x, y, yaw, d = det
        t.kf.R = np.eye(2) * MODELS[t.kind].meas ** 2
        t.kf.update(np.array([x, y]))
        t.hits += 1
        t.misses = 0
        if t.hits >= self.config.confirm_hits:
            t.confirmed = True
            # End-on a bicycle has a pedestrian's footprint; its speed tells them apart (people walk < 2 m/s).
            if t.kind == "pedestrian" and math.hypot(t.kf.x[2], t.kf.x[3]) >= self.config.cyclist_speed:
                t.kind = "cyclist"
        w = self.config.size_smoothing
        t.length += w * (d.length - t.length)
        t.width += w * (d.width - t.width)
        t.height += w * (d.height - t.height)
        t.z += w * (d.z - t.z)
        t.confidence += w * (d.confidence - t.confidence)
        # Box yaw is known modulo pi: take the representative nearest the track's heading.
        ref = self._heading(t)
        if abs(_wrap(yaw - ref)) > 0.5 * math.pi:
            yaw = _wrap(yaw + math.pi)
        t.yaw_box = _wrap(t.yaw_box + w * _wrap(yaw - t.yaw_box))

    def _birth(self, x: float, y: float, yaw: float, d: DetectedObject, stamp: float) -> None:
        kind = d.kind if d.kind in MODELS else "unknown"
        t = Track(
            id=f"{self.prefix}{self._next}",
            kind=kind,
            kf=_filter(x, y, MODELS[kind]),
            born=stamp,
            length=d.length,
            width=d.width,
            height=d.height,
            z=d.z,
            yaw_box=yaw,
            confidence=d.confidence,
        )
        self._next += 1
        if self.config.confirm_hits <= 1:
            t.confirmed = True
        self.tracks.append(t)

    # --- output --------------------------------------------------------------------------------

    def _heading(self, t: Track) -> float:
        vx, vy = float(t.kf.x[2]), float(t.kf.x[3])
        if math.hypot(vx, vy) >= self.config.moving_speed:
            t.heading_known = True
            return math.atan2(vy, vx)
        return t.yaw_box

    def output(self, t: Track) -> TrackedObject:
        """The track as S_mo = [x, y, psi, v, a] with its box and the 5x5 covariance (see the module doc)."""
        xs, P = t.kf.x, t.kf.P
        vx, vy, ax, ay = (float(v) for v in xs[2:6])
        v = math.hypot(vx, vy)
        J = np.zeros((5, 6))
        J[0, 0] = J[1, 1] = 1.0
        if v >= self.config.moving_speed:
            psi = math.atan2(vy, vx)
            a = (vx * ax + vy * ay) / v
            J[2, 2], J[2, 3] = -vy / v**2, vx / v**2
            J[3, 2], J[3, 3] = vx / v, vy / v
            J[4, 2] = ax / v - (vx * ax + vy * ay) * vx / v**3
            J[4, 3] = ay / v - (vx * ax + vy * ay) * vy / v**3
            J[4, 4], J[4, 5] = vx / v, vy / v
            cov = J @ P @ J.T
            if abs(_wrap(psi - t.yaw_box)) > 0.5 * math.pi:  # resolve the box's pi ambiguity by the motion
                t.yaw_box = _wrap(t.yaw_box + math.pi)
        else:
            # Slow: heading from the box, speed as the norm along it (its sign is unknown), a along it.
            psi = t.yaw_box
            cp, sp = math.cos(psi), math.sin(psi)
            a = cp * ax + sp * ay
            J[3, 2], J[3, 3] = cp, sp
            J[4, 4], J[4, 5] = cp, sp
            cov = J @ P @ J.T
            cov[2, 2] = 0.2**2 if t.heading_known else (0.5 * math.pi) ** 2 / 3.0
        cov = 0.5 * (cov + cov.T)
        return TrackedObject(
            id=t.id,
            kind=t.kind,  # type: ignore[arg-type]
            state="coasting" if t.misses else "confirmed",
            confidence=float(min(max(t.confidence, 0.0), 1.0)),
            x=float(xs[0]),
            y=float(xs[1]),
            yaw=float(psi),
            v=float(v),
            a=float(a),
            z=float(t.z),
            length=float(max(t.length, self.config.cyclist_length) if t.kind == "cyclist" else t.length),
            width=float(t.width),
            height=float(t.height),
            covariance=[float(c) for c in cov.ravel()],
            age=float((self.stamp or 0.0) - t.born),
            hits=t.hits,
            misses=t.misses,
        )
