"""Navigation sensors and the ego state estimate (paper §III-B: Ψ in, X̂ = [x, y, θ, v, a] out).

Published per session (keys in schemas/keys.py): the simulator's GNSS (`session_gnss`), IMU
(`session_imu`) and speedometer (`session_speedometer`), each message with its own `stamp` (sim time
of the measurement, s); the localization service's EgoEstimate (`session_ego_estimate`) at the IMU rate.

Frames: GNSS in WGS84 degrees, converted from the map frame by `paas.maps.geodesy` (CARLA's
formula on the map's OpenDRIVE geoReference). IMU axes are the vehicle body frame, right-handed
x forward, y left, z up (the accelerometer measures specific force: +9.81 m/s^2 on z at rest; the
gyroscope z rate is counter-clockwise positive, d(yaw)/dt). The compass follows CARLA: radians,
0 = north (+y of the map frame), increasing clockwise (east = pi/2), in [0, 2 pi): compass = pi/2 - yaw.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from schemas.common import SCHEMA_VERSION, Status, Struct

M = msgspec.Meta

ESTIMATE_STATE = ("x", "y", "yaw", "v", "a")
"""Order of EgoEstimate.covariance's rows and columns."""

RejectReason = Literal["invalid", "stale", "duplicate", "future", "gated", "uninitialised"]


class GnssFix(Struct, kw_only=True):
    """One GNSS fix of the ego's antenna (at the box centre)."""

    version: int = SCHEMA_VERSION
    session: str
    stamp: Annotated[float, M(description="sim time of the fix, s")]
    latitude: Annotated[float, M(description="WGS84, degrees")]
    longitude: Annotated[float, M(description="WGS84, degrees")]
    altitude: Annotated[float, M(description="m")] = 0.0


class ImuSample(Struct, kw_only=True):
    """One IMU sample in the body frame (x forward, y left, z up) plus the compass heading."""

    version: int = SCHEMA_VERSION
    session: str
    stamp: Annotated[float, M(description="sim time of the sample, s")]
    accel_x: Annotated[float, M(description="specific force, forward, m/s^2")]
    accel_y: Annotated[float, M(description="specific force, left, m/s^2")]
    accel_z: Annotated[float, M(description="specific force, up (about +9.81 at rest), m/s^2")]
    gyro_x: Annotated[float, M(description="roll rate, rad/s")] = 0.0
    gyro_y: Annotated[float, M(description="pitch rate, rad/s")] = 0.0
    gyro_z: Annotated[float, M(description="yaw rate, counter-clockwise, rad/s")]
    compass: Annotated[float, M(description="heading, rad, 0 = north, clockwise (CARLA), [0, 2 pi)")]


class SpeedSample(Struct, kw_only=True):
    """The speedometer: the ego's forward speed."""

    version: int = SCHEMA_VERSION
    session: str
    stamp: Annotated[float, M(description="sim time of the sample, s")]
    speed: Annotated[float, M(description="m/s")]


class EgoEstimate(Struct, kw_only=True):
    """The localization filter's ego state at `stamp` (box centre, map frame), with its covariance."""

    version: int = SCHEMA_VERSION
    session: str
    stamp: Annotated[float, M(description="sim time the estimate is valid at, s")]
    status: Status = "ok"
    converged: Annotated[bool, M(description="covariance small enough to drive on (the planner holds still until)")]
    x: Annotated[float, M(description="box centre x, m")] = 0.0
    y: Annotated[float, M(description="box centre y, m")] = 0.0
    yaw: Annotated[float, M(description="rad, counter-clockwise from +x")] = 0.0
    v: Annotated[float, M(description="speed, m/s")] = 0.0
    a: Annotated[float, M(description="longitudinal acceleration, m/s^2")] = 0.0
    yaw_rate: Annotated[float, M(description="bias-corrected gyro z, low-passed (0.2 s), rad/s")] = 0.0
    kappa: Annotated[
        float, M(description="path curvature yaw_rate v / (v^2 + 0.09), 1/m (yaw_rate / v above ~1 m/s)")
    ] = 0.0
    covariance: Annotated[
        list[float], M(description="5x5 row-major covariance of [x, y, yaw, v, a] (SI units); empty before start-up")
    ] = []
    gyro_bias: Annotated[float, M(description="estimated gyro z bias, rad/s")] = 0.0
    speed_scale: Annotated[float, M(description="estimated speedometer scale error (0.01 = reads 1 % high)")] = 0.0
    accepted: Annotated[dict[str, int], M(description="measurements used, by sensor")] = {}
    rejected: Annotated[dict[str, int], M(description="measurements rejected, by 'sensor.reason'")] = {}
    note: str = ""
