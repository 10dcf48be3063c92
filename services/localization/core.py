"""The localization core: sensor messages in, EgoEstimate out (pure, no bus; the service wraps it).

`Localizer.push(msg)` takes a GnssFix, ImuSample or SpeedSample and returns the EgoEstimate to
publish (after each accepted IMU sample: the IMU rate) or None.  What it does with a message:

1. **Validation**: NaN/inf, latitude/longitude out of range, a fix converted farther than
   `max_fix_distance_m` from the map area, |accel| > 60 m/s², |gyro| > 10 rad/s, compass outside
   [-2π, 4π], speed < -0.5 or > 100 m/s → rejected, counted `<sensor>.invalid`.
2. **Time** (by the message's own stamp): every measurement is applied in stamp order. The filter
   state is kept as a short history (`history_s`, 0.5 s): a message older than the filter's time but
   inside the window is *late*: the filter goes back to the snapshot before it, applies it and
   re-applies the newer ones (exact, as if it had arrived in order); older than the window →
   `<sensor>.stale`; a second message of a sensor with the same stamp → `<sensor>.duplicate`; a stamp
   more than `max_jump_s` past the newest one → `<sensor>.future` (after `reset_after_future`
   consecutive such jumps the filter restarts: the clock really moved).  GNSS and speed samples
   newer than the last IMU sample wait for the IMU sample that covers their stamp (its gyro is the
   interval's input), at most `imu_wait_s`.
3. **Gating**: each update's squared Mahalanobis distance against the χ² quantile
   (`gate_probability`) of its dimension; outliers are counted `<sensor>.gated`.  After
   `gnss_reanchor_after` consecutive gated fixes the position covariance is re-opened (counted
   `gnss.reanchor`) so a filter that lost itself comes back instead of rejecting the truth forever.
4. **Never diverge**: a non-finite or exploding covariance resets the filter (`filter.reset`).

Start-up: the first GNSS fix and compass heading (speed from the speedometer when one came) set the
state; until then measurements are counted `<sensor>.uninitialised`.  `converged` turns true once the
position σ (sqrt(Pxx + Pyy)) < `converge_position_m` and σθ < `converge_heading_deg`, and false again
only when σ exceeds `diverge_position_m` (hysteresis: a 5 s GNSS dropout does not stop the car).
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from paas.maps.geodesy import GeoReference, to_map
from schemas.navigation import EgoEstimate, GnssFix, ImuSample, SpeedSample
from services.localization.ekf import IA, IBG, IKS, ITH, IV, IX, IY, N_STATE, KinematicEKF, Noise

SENSOR_OF = {GnssFix: "gnss", ImuSample: "imu", SpeedSample: "speed"}
_RANK = {"imu": 0, "gnss": 1, "speed": 2}
OMEGA_TAU_S = 0.2  # s, time constant of the reported yaw rate's low-pass
REOPEN = {  # measurement -> (state index, variance added) when it was gated too often in a row
    "gnss": ((IX, 25.0), (IY, 25.0)),
    "compass": ((ITH, 0.1),),
    "accel": ((IA, 25.0),),
    "speed": ((IV, 4.0),),
}
KAPPA_V0 = 0.3  # m/s: curvature = yaw_rate v / (v^2 + V0^2), which is yaw_rate / v above ~1 m/s


@dataclass(frozen=True)
class FilterConfig:
    """Tuning of the localizer (noise defaults match the simulator's default sensors)."""

    noise: Noise = field(default_factory=Noise)
    gate_probability: float = 0.9995
    history_s: float = 0.5
    max_jump_s: float = 1.0
    reset_after_future: int = 10
    imu_wait_s: float = 0.2
    gnss_reanchor_after: int = 20
    reanchor_after: int = 5
    converge_position_m: float = 0.5
    converge_heading_deg: float = 3.0
    diverge_position_m: float = 3.0
    max_fix_distance_m: float = 20_000.0
    initial_speed_sigma: float = 1.0
    initial_gyro_bias_sigma: float = 0.005
    initial_scale_sigma: float = 0.01  # the speedometer spec: 1 % scale error
    use_compass: bool = True
    use_speedometer: bool = True


@dataclass
class _Snapshot:
    x: np.ndarray
    P: np.ndarray
    t: float
    omega_m: float


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class Localizer:
    """EKF + message policy for one ego (see the module doc)."""

    def __init__(
        self, geo: GeoReference, config: FilterConfig | None = None, *, session: str = "local", centre=(0.0, 0.0)
    ) -> None:
        self.geo, self.config, self.session = geo, config or FilterConfig(), session
        self.centre = centre  # map area centre for the plausibility check of fixes
        self.accepted: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self._gate = {
            1: float(chi2.ppf(self.config.gate_probability, 1)),
            2: float(chi2.ppf(self.config.gate_probability, 2)),
        }
        self.reset(count=False)

    # -- state -------------------------------------------------------------------------------
    def reset(self, *, count: bool = True) -> None:
        if count:
            self.rejected["filter.reset"] += 1
        self.kf: KinematicEKF | None = None
        self.t: float | None = None  # filter time: stamp of the last applied measurement
        self.newest: float | None = None  # newest stamp seen (accepted)
        self.converged = False
        self._events: list[tuple[tuple[float, int, int], object]] = []  # applied, sorted by key
        self._snaps: list[_Snapshot] = []  # state before each applied event
        self._pending: list[tuple[tuple[float, int, int], object]] = []  # waiting for IMU coverage
        self._seen: set[tuple[str, float]] = set()
        self._last_imu: float | None = None
        self._first_fix: np.ndarray | None = None
        self._first_compass: float | None = None
        self._last_speed: float | None = None
        self._future_run = 0
        self._gated_run: dict[str, int] = {}
        self._seq = 0
        self._omega_f = 0.0

    # -- input -------------------------------------------------------------------------------
    def push(self, msg) -> EgoEstimate | None:
        """Take one sensor message; the estimate to publish (after an IMU sample) or None."""
        sensor = SENSOR_OF.get(type(msg))
        if sensor is None:
            raise TypeError(f"not a navigation message: {type(msg).__name__}")
        z = self._validate(sensor, msg)
        if z is None:
            self.rejected[f"{sensor}.invalid"] += 1
            return None
        stamp = float(msg.stamp)
        if (sensor, stamp) in self._seen:
            self.rejected[f"{sensor}.duplicate"] += 1
            return None
        if self.newest is not None and stamp > self.newest + self.config.max_jump_s:
            self._future_run += 1
            if self._future_run < self.config.reset_after_future:
                self.rejected[f"{sensor}.future"] += 1
                return None
            self.reset()
        self._future_run = 0
        horizon = (self.t if self.t is not None else -math.inf) - self.config.history_s
        if stamp < horizon:
            self.rejected[f"{sensor}.stale"] += 1
            return None
        self._seen.add((sensor, stamp))
        self.newest = stamp if self.newest is None else max(self.newest, stamp)
        self._seq += 1
        key = (stamp, _RANK[sensor], self._seq)  # same stamp: IMU (the input) first, then a fixed order
        event = (key, (sensor, z))
        if self.kf is None:
            self._startup(sensor, z)
            return None
        if sensor == "imu":
            self._last_imu = stamp if self._last_imu is None else max(self._last_imu, stamp)
            self._insert(event)
            self._flush_pending(all_covered=False)
            self._trim()
            return self.estimate()
        if self._last_imu is None or stamp > self._last_imu:
            bisect.insort(self._pending, event, key=lambda e: e[0])
            self._flush_pending(all_covered=False)
            return None
        self._insert(event)
        self._trim()
        return None

    def push_all(self, msgs) -> EgoEstimate | None:
        """Push several messages; the last estimate they produced (None: none did)."""
        est = None
        for m in msgs:
            est = self.push(m) or est
        return est

    def _validate(self, sensor: str, msg) -> np.ndarray | None:
        if not _finite(float(msg.stamp)):
            return None
        if sensor == "gnss":
            lat, lon, alt = msg.latitude, msg.longitude, msg.altitude
            if not _finite(lat, lon, alt) or abs(lat) > 89.0 or abs(lon) > 180.0 or abs(alt) > 10_000.0:
                return None
            x, y, _ = to_map(self.geo, lat, lon, alt)
            if not _finite(x, y) or math.hypot(x - self.centre[0], y - self.centre[1]) > self.config.max_fix_distance_m:
                return None
            return np.array([x, y])
        if sensor == "imu":
            vals = (msg.accel_x, msg.accel_y, msg.accel_z, msg.gyro_x, msg.gyro_y, msg.gyro_z, msg.compass)
            if not _finite(*vals):
                return None
            if math.hypot(msg.accel_x, msg.accel_y, msg.accel_z) > 60.0 or max(map(abs, vals[3:6])) > 10.0:
                return None
            if not -2 * math.pi <= msg.compass <= 4 * math.pi:
                return None
            return np.array([msg.gyro_z, msg.accel_x, msg.compass])
        if not _finite(msg.speed) or not -0.5 <= msg.speed <= 100.0:
            return None
        return np.array([msg.speed])

    def _startup(self, sensor: str, z: np.ndarray) -> None:
        """Collect the first fix and compass heading; initialise the filter once both came."""
        if sensor == "gnss":
            self._first_fix = z
        elif sensor == "imu":
            self._first_compass = float(z[2])
        else:
            self._last_speed = float(z[0])
        self.rejected[f"{sensor}.uninitialised"] += 1
        if self._first_fix is None or self._first_compass is None:
            return
        cfg, nz = self.config, self.config.noise
        kf = KinematicEKF(nz)
        v0 = max(self._last_speed or 0.0, 0.0)
        kf.x = np.array([[self._first_fix[0], self._first_fix[1], 0.5 * math.pi - self._first_compass, v0, 0, 0, 0]]).T
        kf.x[ITH, 0] = math.remainder(kf.x[ITH, 0], 2.0 * math.pi)
        sv = nz.speed if self._last_speed is not None else cfg.initial_speed_sigma
        kf.P = np.diag(
            [
                nz.gnss_m**2,
                nz.gnss_m**2,
                nz.compass_rad**2,
                sv**2,
                1.0,
                cfg.initial_gyro_bias_sigma**2,
                cfg.initial_scale_sigma**2,
            ]
        )
        if self._last_speed is not None:
            # z = v (1 + k): the first reading leaves v and the scale error anti-correlated
            sk2 = cfg.initial_scale_sigma**2
            kf.P[IV, IV] += v0 * v0 * sk2
            kf.P[IV, IKS] = kf.P[IKS, IV] = -v0 * sk2
        self.kf = kf
        self.t = self.newest
        self._last_imu = self.newest

    # -- the time line -----------------------------------------------------------------------
    def _insert(self, event) -> None:
        """Apply `event` in stamp order: directly when newest, else rewind to the snapshot before it and replay."""
        key = event[0]
        keys = [e[0] for e in self._events]
        i = bisect.bisect(keys, key)
        if i == len(self._events):
            self._apply(event)
            return
        if i == 0 and not self._snaps:
            self.rejected[f"{event[1][0]}.stale"] += 1
            return
        self._restore(self._snaps[i])
        replay = self._events[i:]
        del self._events[i:]
        del self._snaps[i:]
        self.accepted["late"] += 1
        self._apply(event)
        for e in replay:
            self._apply(e, recount=False)

    def _flush_pending(self, *, all_covered: bool) -> None:
        """Apply waiting GNSS/speed samples once an IMU sample covers them (or they waited too long)."""
        limit = self._last_imu if self._last_imu is not None else -math.inf
        newest = self.newest if self.newest is not None else -math.inf
        while self._pending:
            key = self._pending[0][0]
            if key[0] <= limit or all_covered or key[0] < newest - self.config.imu_wait_s:
                self._insert(self._pending.pop(0))
            else:
                break

    def _trim(self) -> None:
        """Forget events older than the history window (their snapshots with them)."""
        if self.t is None:
            return
        cut = self.t - self.config.history_s
        n = 0
        while n < len(self._events) - 1 and self._events[n][0][0] < cut:
            n += 1
        if n:
            del self._events[:n]
            del self._snaps[:n]
        self._seen = {s for s in self._seen if s[1] >= cut - 1e-9}

    def _restore(self, snap: _Snapshot) -> None:
        kf = self.kf
        kf.x, kf.P, kf.omega_m = snap.x.copy(), snap.P.copy(), snap.omega_m
        self.t = snap.t

    def _apply(self, event, *, recount: bool = True) -> None:
        (stamp, _, _), (sensor, z) = event
        kf = self.kf
        self._snaps.append(_Snapshot(kf.x.copy(), kf.P.copy(), self.t, kf.omega_m))
        self._events.append(event)
        if sensor == "imu":
            kf.omega_m = float(z[0])
            # low-passed bias-corrected yaw rate, for the reported yaw rate and curvature only
            h = min(max(stamp - self.t, 0.0) / OMEGA_TAU_S, 1.0)
            self._omega_f += h * (kf.omega() - self._omega_f)
        kf.predict_dt(stamp - self.t)
        self.t = max(self.t, stamp)
        if sensor == "imu":
            self._update("accel", z[1:2], recount)
            if self.config.use_compass:
                self._update("compass", z[2:3], recount)
        elif sensor == "gnss":
            self._update("gnss", z, recount)
        elif self.config.use_speedometer:
            if z[0] <= 0.0:
                # a speedometer reads |v| clipped at 0: a zero is the censored negative half of the noise,
                # whose mean is -σ sqrt(2/π); using 0 itself would bias a standing car forward
                z = np.array([-self.config.noise.speed * math.sqrt(2.0 / math.pi)])
            self._update("speed", z, recount)
        self._check()

    def _update(self, kind: str, z: np.ndarray, recount: bool) -> bool:
        ok, _ = self.kf.gated_update(kind, z, self._gate[len(z)])
        if recount:
            if ok:
                self.accepted[kind] += 1
            else:
                self.rejected[f"{kind}.gated"] += 1
        run = 0 if ok else self._gated_run.get(kind, 0) + 1
        limit = self.config.gnss_reanchor_after if kind == "gnss" else self.config.reanchor_after
        if run >= limit:
            # a run of rejections means the filter, not the sensor, is wrong: re-open what it measures
            for i, var in REOPEN[kind]:
                self.kf.P[i, i] += var
            run = 0
            self.rejected[f"{kind}.reanchor"] += 1
        self._gated_run[kind] = run
        return ok

    def _check(self) -> None:
        """Keep P symmetric and sane; reset when the filter blew up."""
        kf = self.kf
        kf.P = 0.5 * (kf.P + kf.P.T)
        if not (np.all(np.isfinite(kf.P)) and np.all(np.isfinite(kf.x))) or kf.P[IX, IX] + kf.P[IY, IY] > 1e6:
            self.reset()
            return
        sp = math.sqrt(max(kf.P[IX, IX] + kf.P[IY, IY], 0.0))
        sth = math.degrees(math.sqrt(max(kf.P[ITH, ITH], 0.0)))
        if not self.converged and sp < self.config.converge_position_m and sth < self.config.converge_heading_deg:
            self.converged = True
        elif self.converged and sp > self.config.diverge_position_m:
            self.converged = False

    # -- output ------------------------------------------------------------------------------
    def state(self) -> np.ndarray | None:
        return None if self.kf is None else self.kf.x[:, 0].copy()

    def estimate(self) -> EgoEstimate:
        """The EgoEstimate at the filter's time (status 'error' with converged False before start-up)."""
        counts = {"accepted": dict(self.accepted), "rejected": dict(self.rejected)}
        kf = self.kf
        if kf is None or self.t is None:
            return EgoEstimate(
                session=self.session,
                stamp=self.newest or 0.0,
                status="error",
                converged=False,
                note="initialising",
                **counts,
            )
        x = kf.x[:, 0]
        w = self._omega_f
        v = float(x[IV])
        return EgoEstimate(
            session=self.session,
            stamp=float(self.t),
            converged=self.converged,
            x=float(x[IX]),
            y=float(x[IY]),
            yaw=float(x[ITH]),
            v=max(v, 0.0),
            a=float(x[IA]),
            yaw_rate=w,
            kappa=float(np.clip(w * v / (v * v + KAPPA_V0**2), -0.25, 0.25)),
            covariance=[float(c) for c in kf.P[:5, :5].ravel()],
            gyro_bias=float(x[IBG]),
            speed_scale=float(x[IKS]),
            **counts,
        )


assert N_STATE == 7
