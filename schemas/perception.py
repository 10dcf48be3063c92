"""Perception contract v1: the simulator's LiDAR sweeps and the perception service's objects.

Keys (schemas/keys.py): `session_lidar` carries :class:`LidarSweep`, `session_detections` the
per-sweep :class:`Detections` of the detector, `session_tracks` the :class:`TrackedObjects` that
prediction and the planner's pipeline consume instead of ground truth (the paper's
S_mo = [x, y, psi, v, a], section III-C).

Frames (schemas/FRAMES.md): sweep points are in the LiDAR's **sensor** frame, given by the sweep's
`extrinsics` relative to the vehicle **body** frame; detections are in the body frame at the sweep's
`stamp_end`; tracks are in the **map** frame. SI units; angles in radians.

Point layout of `LidarSweep.points` (`layout == "xyzi_f32le"`): `count` records of 16 bytes, each
four little-endian IEEE-754 float32 values (x, y, z, intensity): x, y, z in metres in the sensor
frame, intensity in [0, 1]. Decode with `numpy.frombuffer(points, "<f4").reshape(count, 4)`. On the
wire `points` is a msgpack bin; the JSON Schema describes its JSON form (a base64 string).
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from schemas.common import SCHEMA_VERSION, ErrorInfo, Status, Struct

M = msgspec.Meta

POINT_LAYOUT = "xyzi_f32le"
"""The only point layout of v1: float32 little-endian (x, y, z, intensity) records."""
POINT_STRIDE = 16
"""Bytes per point of `POINT_LAYOUT`."""
MAX_POINTS = 262_144
"""Largest `count` a consumer must accept (a 64-channel, 4096-column sweep)."""

PointLayout = Literal["xyzi_f32le"]
ObjectClass = Literal["vehicle", "pedestrian", "cyclist", "unknown"]
TrackState = Literal["tentative", "confirmed", "coasting"]
PoseSource = Literal["ground_truth", "localization"]


class Extrinsics(Struct, kw_only=True):
    """A sensor's pose in the vehicle body frame (origin at the box centre on the ground, x forward, z up)."""

    x: Annotated[float, M(description="forward of the box centre, m")] = 0.0
    y: Annotated[float, M(description="left of the box centre, m")] = 0.0
    z: Annotated[float, M(description="above the ground, m")] = 0.0
    roll: Annotated[float, M(description="about body x, rad")] = 0.0
    pitch: Annotated[float, M(description="about body y, rad")] = 0.0
    yaw: Annotated[float, M(description="about body z, counter-clockwise from body x, rad")] = 0.0


class LidarSweep(Struct, kw_only=True):
    """One full rotation of a LiDAR, on `.../sensors/lidar` (see the module doc for the point layout)."""

    version: int = SCHEMA_VERSION
    session: str
    tick: Annotated[int, M(description="tick at the sweep's end")]
    sensor: Annotated[str, M(description="sensor name, e.g. 'lidar_top'")] = "lidar_top"
    frame: Literal["sensor"] = "sensor"
    stamp_start: Annotated[float, M(description="sim time the rotation started, s")]
    stamp_end: Annotated[float, M(description="sim time the rotation ended, s (points are at this instant)")]
    extrinsics: Extrinsics
    channels: Annotated[int, M(description="number of laser channels (rows)")] = 32
    lower_fov: Annotated[float, M(description="elevation of the lowest channel, rad")] = -0.5235987755982988
    upper_fov: Annotated[float, M(description="elevation of the highest channel, rad (channels evenly spaced)")] = (
        0.17453292519943295
    )
    columns: Annotated[int, M(description="azimuth steps per rotation")] = 0
    max_range: Annotated[float, M(description="m")] = 70.0
    layout: PointLayout = "xyzi_f32le"
    count: Annotated[int, M(description="number of points (returns); len(points) == 16 * count")] = 0
    points: Annotated[bytes, M(description="count x (x, y, z, intensity) float32 little-endian")] = b""


class DetectedObject(Struct, kw_only=True):
    """One object found in one sweep: an oriented 3D box in the vehicle body frame."""

    kind: ObjectClass
    confidence: Annotated[float, M(description="0..1")]
    x: Annotated[float, M(description="box centre, body frame, m")]
    y: Annotated[float, M(description="box centre, body frame, m")]
    z: Annotated[float, M(description="box centre height above the ground, m")] = 0.0
    yaw: Annotated[float, M(description="box heading in the body frame, rad (the detector knows it modulo pi)")]
    length: Annotated[float, M(description="along yaw, m")]
    width: Annotated[float, M(description="m")]
    height: Annotated[float, M(description="m")]
    points: Annotated[int, M(description="LiDAR returns on the object")] = 0


class Detections(Struct, kw_only=True):
    """Every object the detector found in one sweep, on `.../perception/detections`."""

    version: int = SCHEMA_VERSION
    session: str
    tick: int
    stamp: Annotated[float, M(description="the sweep's stamp_end, s")]
    frame: Literal["body"] = "body"
    detector: Annotated[str, M(description="'classical' (clustering + L-shape) or a network's name")] = "classical"
    status: Annotated[Status, M(description="'error': the sweep was rejected (see error), no objects")] = "ok"
    error: ErrorInfo | None = None
    objects: list[DetectedObject] = []
    latency: Annotated[float, M(description="wall time of the detection, s")] = 0.0


class TrackedObject(Struct, kw_only=True):
    """One tracked moving object: S_mo = [x, y, psi, v, a] with its box and covariance, map frame."""

    id: Annotated[str, M(description="stable track id")]
    kind: ObjectClass
    state: TrackState = "confirmed"
    confidence: Annotated[float, M(description="0..1")] = 1.0
    x: Annotated[float, M(description="box centre, map frame, m")]
    y: Annotated[float, M(description="box centre, map frame, m")]
    yaw: Annotated[float, M(description="heading psi, rad")]
    v: Annotated[float, M(description="speed along yaw, m/s")]
    a: Annotated[float, M(description="acceleration along yaw, m/s^2")] = 0.0
    z: Annotated[float, M(description="box centre height above the ground, m")] = 0.0
    length: Annotated[float, M(description="m")]
    width: Annotated[float, M(description="m")]
    height: Annotated[float, M(description="m")]
    covariance: Annotated[
        list[float], M(description="5x5 row-major covariance of [x, y, yaw, v, a] (m, rad, m/s, m/s^2 squared)")
    ] = []
    age: Annotated[float, M(description="time since the track was born, s")] = 0.0
    hits: Annotated[int, M(description="sweeps with an associated detection")] = 0
    misses: Annotated[int, M(description="consecutive sweeps without one")] = 0


class TrackedObjects(Struct, kw_only=True):
    """The tracker's output per sweep, on `.../perception/tracks`."""

    version: int = SCHEMA_VERSION
    session: str
    tick: int
    stamp: Annotated[float, M(description="the sweep's stamp_end, s")]
    frame: Literal["map"] = "map"
    pose_source: Annotated[PoseSource, M(description="which ego pose put the objects into the map frame")] = (
        "ground_truth"
    )
    status: Annotated[Status, M(description="'error': the sweep was rejected (see error); tracks not updated")] = "ok"
    error: ErrorInfo | None = None
    objects: list[TrackedObject] = []
    latency: Annotated[float, M(description="wall time from sweep received to tracks out, s")] = 0.0


class PointsError(ValueError):
    """A sweep's points do not match its layout or count (the consumer answers `invalid_value`)."""


def encode_points(points) -> bytes:
    """(N, 4) array-like of (x, y, z, intensity) -> the `xyzi_f32le` bytes of `LidarSweep.points`."""
    import numpy as np

    arr = np.ascontiguousarray(points, dtype="<f4")
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise PointsError(f"points must have shape (N, 4), got {arr.shape}")
    return arr.tobytes()


def decode_points(sweep: LidarSweep):
    """The (count, 4) float32 array of a sweep; PointsError when layout, count, size or values are wrong."""
    import numpy as np

    if sweep.layout != POINT_LAYOUT:
        raise PointsError(f"layout {sweep.layout!r} is not {POINT_LAYOUT!r}")
    if not 0 <= sweep.count <= MAX_POINTS:
        raise PointsError(f"count {sweep.count} outside 0..{MAX_POINTS}")
    if len(sweep.points) != POINT_STRIDE * sweep.count:
        raise PointsError(
            f"points has {len(sweep.points)} bytes, count {sweep.count} needs {POINT_STRIDE * sweep.count}"
        )
    arr = np.frombuffer(sweep.points, dtype="<f4").reshape(sweep.count, 4)
    if not np.isfinite(arr).all():
        raise PointsError("points contain NaN or inf")
    return arr
