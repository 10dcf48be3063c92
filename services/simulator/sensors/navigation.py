"""The ego's navigation sensors (CARLA's GNSS, IMU with compass, and speedometer), from the true state.

Pure and seeded: :class:`NavigationSensors` turns the ego's true box-centre state every tick into the
messages of schemas/navigation.py, each with its own stamp, at the configured rates (multiples of
the 0.05 s tick).  Models (defaults are the issue's "realistic" noise, used for the accuracy targets):

* GNSS (10 Hz): true (x, y, z) + constant bias + white noise (σ 1 m horizontal, 1.5 m vertical),
  then CARLA's geodetic conversion on the map's geoReference (`paas.maps.geodesy`).  Dropouts are
  time windows without fixes (a tunnel).
* IMU (20 Hz), body frame x forward, y left, z up, for the kinematic bicycle whose box centre lies
  ``rear_to_centre`` ahead of the rear axle: gyro z = mean yaw rate over the last tick (ω) + bias +
  white noise σ 0.01 rad/s, the bias a random walk (σ 2e-4 rad/s/√s, start N(0, 0.002)); gyro x, y
  noise only; accelerometer (σ 0.1 m/s²) = specific force at the centre: ``a - r ω²`` forward,
  ``v ω + r dω/dt`` left, +g up; compass (σ 2°) = π/2 - yaw in CARLA's convention (0 = north,
  clockwise), wrapped to [0, 2π).
* Speedometer (20 Hz): ``v (1 + scale_error) + N(0, 0.1 m/s)``, never negative.

The IMU reports the mean rates of the interval that ends at its stamp (as an integrating IMU does),
so a filter that predicts over (t_k-1, t_k] with the sample stamped t_k uses the right inputs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from paas.maps.geodesy import GeoReference, to_geodetic
from schemas.navigation import GnssFix, ImuSample, SpeedSample

GRAVITY = 9.81


@dataclass(frozen=True)
class GnssSpec:
    rate_hz: float = 10.0
    sigma_m: float = 1.0  # horizontal white noise per axis, m
    sigma_alt_m: float = 1.5
    bias_m: tuple[float, float] = (0.0, 0.0)  # constant (east, north) offset, m
    dropouts: tuple[tuple[float, float], ...] = ()  # [t0, t1) windows of sim time without fixes, s


@dataclass(frozen=True)
class ImuSpec:
    rate_hz: float = 20.0
    accel_sigma: float = 0.1  # m/s^2
    gyro_sigma: float = 0.01  # rad/s
    gyro_bias_walk: float = 2e-4  # rad/s per sqrt(s)
    gyro_bias_sigma0: float = 0.002  # rad/s, spread of the initial bias
    compass_sigma_deg: float = 2.0


@dataclass(frozen=True)
class SpeedometerSpec:
    rate_hz: float = 20.0
    sigma: float = 0.1  # m/s
    scale_error: float = 0.01  # reads 1 % high


@dataclass(frozen=True)
class NavigationSpec:
    """Noise and rates of the three sensors (a scenario's `navigation:` section overrides them)."""

    gnss: GnssSpec = field(default_factory=GnssSpec)
    imu: ImuSpec = field(default_factory=ImuSpec)
    speedometer: SpeedometerSpec = field(default_factory=SpeedometerSpec)
    rear_to_centre: float = 1.45  # m, IMU/GNSS at the box centre, ahead of the rear axle

    def with_gnss(self, **changes) -> NavigationSpec:
        return dataclasses.replace(self, gnss=dataclasses.replace(self.gnss, **changes))


def _every(rate_hz: float, dt: float) -> int:
    """Ticks between samples of a sensor at `rate_hz` (the rate must divide the tick rate)."""
    n = round(1.0 / (rate_hz * dt))
    if n < 1 or abs(n * rate_hz * dt - 1.0) > 1e-6:
        raise ValueError(f"sensor rate {rate_hz:g} Hz is not the tick rate {1 / dt:g} Hz divided by an integer")
    return n


def wrap_2pi(angle: float) -> float:
    return angle % (2.0 * math.pi)


def compass_of_yaw(yaw: float) -> float:
    """CARLA compass (0 = north, clockwise) of a map-frame yaw (counter-clockwise from east)."""
    return wrap_2pi(0.5 * math.pi - yaw)


class NavigationSensors:
    """Seeded sensor models for one ego; call :meth:`sample` once per tick with the true state."""

    def __init__(
        self,
        spec: NavigationSpec,
        geo: GeoReference,
        *,
        seed: int = 0,
        session: str = "local",
        dt: float = 0.05,
    ) -> None:
        self.spec, self.geo, self.session, self.dt = spec, geo, session, dt
        self._rng = np.random.default_rng([0x4E41_5649, int(seed)])  # own stream: the world's is untouched
        self._n_gnss = _every(spec.gnss.rate_hz, dt)
        self._n_imu = _every(spec.imu.rate_hz, dt)
        self._n_speed = _every(spec.speedometer.rate_hz, dt)
        self.gyro_bias = float(self._rng.normal(0.0, spec.imu.gyro_bias_sigma0))
        self._prev: tuple[float, float, float, float] | None = None  # stamp, yaw, v, omega

    def gnss_available(self, stamp: float) -> bool:
        return not any(t0 <= stamp < t1 for t0, t1 in self.spec.gnss.dropouts)

    def sample(self, tick: int, stamp: float, x: float, y: float, yaw: float, v: float, z: float = 0.0) -> list:
        """The messages due at this tick, in publishing order: GNSS, speedometer, then IMU (last).

        (x, y, yaw, v): the ego's true box-centre pose and speed at `stamp`."""
        rng, spec = self._rng, self.spec
        prev = self._prev
        if prev is None or stamp <= prev[0]:
            omega, v_prev, omega_prev, h = 0.0, v, 0.0, self.dt
        else:
            h = stamp - prev[0]
            omega = math.remainder(yaw - prev[1], 2.0 * math.pi) / h
            v_prev, omega_prev = prev[2], prev[3]
        self._prev = (stamp, yaw, v, omega)
        # the gyro bias walks every tick, sampled or not
        self.gyro_bias += float(rng.normal(0.0, spec.imu.gyro_bias_walk * math.sqrt(h)))
        out: list = []
        if tick % self._n_gnss == 0 and self.gnss_available(stamp):
            g = spec.gnss
            ex, ny, nz = rng.normal(0.0, 1.0, 3)
            lat, lon, alt = to_geodetic(
                self.geo, x + g.bias_m[0] + g.sigma_m * ex, y + g.bias_m[1] + g.sigma_m * ny, z + g.sigma_alt_m * nz
            )
            out.append(GnssFix(session=self.session, stamp=stamp, latitude=lat, longitude=lon, altitude=alt))
        if tick % self._n_speed == 0:
            s = spec.speedometer
            speed = max(0.0, v * (1.0 + s.scale_error) + float(rng.normal(0.0, s.sigma)))
            out.append(SpeedSample(session=self.session, stamp=stamp, speed=speed))
        if tick % self._n_imu == 0:
            i, r = spec.imu, spec.rear_to_centre
            a_long = (v - v_prev) / h
            alpha = (omega - omega_prev) / h
            n = rng.normal(0.0, 1.0, 7)
            out.append(
                ImuSample(
                    session=self.session,
                    stamp=stamp,
                    accel_x=a_long - r * omega * omega + i.accel_sigma * float(n[0]),
                    accel_y=0.5 * (v + v_prev) * omega + r * alpha + i.accel_sigma * float(n[1]),
                    accel_z=GRAVITY + i.accel_sigma * float(n[2]),
                    gyro_x=i.gyro_sigma * float(n[3]),
                    gyro_y=i.gyro_sigma * float(n[4]),
                    gyro_z=omega + self.gyro_bias + i.gyro_sigma * float(n[5]),
                    compass=compass_of_yaw(yaw + math.radians(i.compass_sigma_deg) * float(n[6])),
                )
            )
        return out
