"""Decode and validate a plan request; every failure names the field and carries an error code.

msgspec checks types and required fields while decoding; this module adds what types cannot
say: finiteness, ranges, consistent lengths, the reference path's shape and the size limits.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from schemas.common import SCHEMA_VERSION
from schemas.planner import (
    MAX_HYPOTHESES,
    MAX_MESSAGE_BYTES,
    MAX_OBSTACLES,
    MAX_PATH_POINTS,
    MAX_PREDICTION_SAMPLES,
    PlanRequest,
)

MAX_SAMPLES_PER_AXIS = 41  # entries of lateral_offsets / speed_offsets / horizons / stop_offsets
MAX_TIME_STEPS = 400  # horizon / dt
MIN_POINT_SPACING = 1e-3  # m, closer consecutive path points count as duplicates


class RequestError(Exception):
    """A request the planner cannot serve; `code` is one of schemas.common.ERROR_CODES."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


class _VersionProbe(msgspec.Struct):
    version: int | None = None
    request_id: str | None = None
    stamp: float | None = None


_probe_decoder = msgspec.msgpack.Decoder(_VersionProbe)
_request_decoder = msgspec.msgpack.Decoder(PlanRequest)


def probe(payload: bytes) -> tuple[str, float]:
    """request_id and stamp of a payload, as far as they can be read (for echoing in errors)."""
    try:
        p = _probe_decoder.decode(payload)
        return (p.request_id or ""), float(p.stamp) if p.stamp is not None and math.isfinite(p.stamp) else 0.0
    except (msgspec.DecodeError, msgspec.ValidationError, ValueError, TypeError):
        return "", 0.0


def decode_request(payload: bytes) -> PlanRequest:
    """Bytes -> validated PlanRequest, or RequestError."""
    if len(payload) > MAX_MESSAGE_BYTES:
        raise RequestError("too_large", f"message is {len(payload)} bytes, limit {MAX_MESSAGE_BYTES}")
    try:
        p = _probe_decoder.decode(payload)
    except msgspec.ValidationError as e:  # a subclass of DecodeError: catch it first
        msg = str(e)
        if "Expected `object`" in msg and "at `$." not in msg:
            raise RequestError("malformed", f"payload must be a msgpack map: {msg}") from None
        raise RequestError("unsupported_version" if "$.version" in msg else "invalid_field", msg) from None
    except msgspec.DecodeError as e:
        raise RequestError("malformed", f"payload is not valid msgpack: {e}") from None
    if p.version is None:
        raise RequestError("unsupported_version", f"version: missing; this planner speaks version {SCHEMA_VERSION}")
    if p.version != SCHEMA_VERSION:
        raise RequestError(
            "unsupported_version",
            f"version: {p.version} is not supported; this planner speaks {SCHEMA_VERSION}",
        )
    try:
        req = _request_decoder.decode(payload)
    except msgspec.ValidationError as e:  # before DecodeError, its base class
        raise RequestError("invalid_field", str(e)) from None
    except msgspec.DecodeError as e:
        raise RequestError("malformed", str(e)) from None
    validate(req)
    return req


def _finite(name: str, value) -> None:
    if type(value) in (float, int) and math.isfinite(value):  # the common scalar: no array round trip
        return
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(np.atleast_1d(arr)))[0])
        where = f"{name}[{bad}]" if arr.ndim else name
        raise RequestError("invalid_value", f"{where}: must be finite, got {np.atleast_1d(arr)[bad]}")


def _range(name: str, value: float, lo: float | None = None, hi: float | None = None, *, strict_lo=False) -> None:
    _finite(name, value)
    if lo is not None and (value <= lo if strict_lo else value < lo):
        raise RequestError("invalid_value", f"{name}: must be {'>' if strict_lo else '>='} {lo}, got {value}")
    if hi is not None and value > hi:
        raise RequestError("invalid_value", f"{name}: must be <= {hi}, got {value}")


def _axis(name: str, values: list[float], lo=None, hi=None, *, strict_lo=False) -> None:
    if not values:
        raise RequestError("invalid_value", f"{name}: must not be empty")
    if len(values) > MAX_SAMPLES_PER_AXIS:
        raise RequestError("too_large", f"{name}: {len(values)} entries, limit {MAX_SAMPLES_PER_AXIS}")
    for i, v in enumerate(values):
        _range(f"{name}[{i}]", v, lo, hi, strict_lo=strict_lo)


def validate(req: PlanRequest) -> None:
    """Semantic checks of a decoded request (RequestError on the first problem found)."""
    path = req.reference_path
    n = len(path.x)
    if len(path.x) > MAX_PATH_POINTS or len(path.y) > MAX_PATH_POINTS:
        raise RequestError("too_large", f"reference_path: {max(n, len(path.y))} points, limit {MAX_PATH_POINTS}")
    if len(req.obstacles) > MAX_OBSTACLES:
        raise RequestError("too_large", f"obstacles: {len(req.obstacles)} entries, limit {MAX_OBSTACLES}")
    for i, ob in enumerate(req.obstacles):
        if len(ob.predictions) > MAX_HYPOTHESES:
            raise RequestError(
                "too_large",
                f"obstacles[{i}].predictions: {len(ob.predictions)} hypotheses, limit {MAX_HYPOTHESES}",
            )
        for j, pr in enumerate(ob.predictions):
            if max(len(pr.x), len(pr.y), len(pr.yaw)) > MAX_PREDICTION_SAMPLES:
                raise RequestError(
                    "too_large", f"obstacles[{i}].predictions[{j}]: over {MAX_PREDICTION_SAMPLES} samples"
                )

    _range("stamp", req.stamp)
    if not req.request_id:
        raise RequestError("invalid_value", "request_id: must not be empty")
    # Reference path shape.
    if n != len(path.y):
        raise RequestError(
            "invalid_reference_path", f"reference_path: x has {n} points but y has {len(path.y)} (ragged)"
        )
    if n == 0:
        raise RequestError("invalid_reference_path", "reference_path: is empty")
    if n == 1:
        raise RequestError("invalid_reference_path", "reference_path: has one point; at least 2 are needed")
    px, py = np.asarray(path.x, dtype=float), np.asarray(path.y, dtype=float)
    if not (np.all(np.isfinite(px)) and np.all(np.isfinite(py))):
        raise RequestError("invalid_value", "reference_path: x/y must be finite (NaN or inf found)")
    spacing = np.hypot(np.diff(px), np.diff(py))
    dup = np.flatnonzero(spacing < MIN_POINT_SPACING)
    if dup.size:
        raise RequestError(
            "invalid_reference_path",
            f"reference_path: points {dup[0]} and {dup[0] + 1} are duplicates (closer than {MIN_POINT_SPACING} m)",
        )
    # Ego.
    e = req.ego
    for f in ("x", "y", "yaw", "a"):
        _range(f"ego.{f}", getattr(e, f))
    _range("ego.v", e.v, 0.0, 100.0)
    _range("ego.length", e.length, 0.0, 30.0, strict_lo=True)
    _range("ego.width", e.width, 0.0, 5.0, strict_lo=True)
    if e.kappa is not None:
        _range("ego.kappa", e.kappa, -10.0, 10.0)
    # Road bounds.
    for side in ("left", "right"):
        b = getattr(req.road, side)
        if isinstance(b, list):
            if len(b) != n:
                raise RequestError(
                    "invalid_value", f"road.{side}: has {len(b)} values but reference_path has {n} points"
                )
            _finite(f"road.{side}", b)
            arr = np.asarray(b, dtype=float)
        else:
            _finite(f"road.{side}", b)
            arr = np.asarray([b], dtype=float)
        if side == "left" and np.any(arr <= 0.0):
            raise RequestError("invalid_value", "road.left: must be > 0 (left of the path)")
        if side == "right" and np.any(arr >= 0.0):
            raise RequestError("invalid_value", "road.right: must be < 0 (right of the path)")
    _range("desired_speed", req.desired_speed, 0.0, 100.0)
    _range("style", req.style, 0.0, 1.0)
    # Obstacles: one vectorised pass; the field-by-field pass runs only to name the first problem.
    if req.obstacles and not _obstacles_plausible(req.obstacles):
        _check_obstacles(req.obstacles)
    for i, st in enumerate(req.stops):
        _range(f"stops[{i}].x", st.x)
        _range(f"stops[{i}].y", st.y)
    if req.target_lane is not None:
        _range("target_lane.d", req.target_lane.d, -20.0, 20.0)
        _range("target_lane.width", req.target_lane.width, 0.5, 10.0)
    # Options.
    o = req.options
    _range("options.dt", o.dt, 0.01, 1.0)
    _range("options.horizon", o.horizon, 0.0, 20.0, strict_lo=True)
    if o.horizon / o.dt > MAX_TIME_STEPS:
        raise RequestError("too_large", f"options: horizon/dt = {o.horizon / o.dt:.0f} steps, limit {MAX_TIME_STEPS}")
    _axis("options.horizons", o.horizons, 0.0, o.horizon + 1e-9, strict_lo=True)
    _axis("options.lateral_offsets", o.lateral_offsets, -20.0, 20.0)
    _axis("options.speed_offsets", o.speed_offsets, -50.0, 50.0)
    _axis("options.stop_offsets", o.stop_offsets, 0.0, 50.0)
    _range("options.deadline_ms", o.deadline_ms, 0.0, 60_000.0, strict_lo=True)
    # Previous trajectory (for stitching).
    pt = req.previous_trajectory
    if pt is not None:
        lengths = {len(getattr(pt, f)) for f in ("t", "x", "y", "yaw", "v", "a", "kappa")}
        if len(lengths) != 1 or len(pt.t) < 2:
            raise RequestError(
                "invalid_value", "previous_trajectory: t, x, y, yaw, v, a, kappa must have equal length >= 2"
            )
        if pt.stamp is None:
            raise RequestError("invalid_value", "previous_trajectory.stamp: required for stitching")
        _range("previous_trajectory.stamp", pt.stamp)
        for f in ("t", "x", "y", "yaw", "v", "a", "kappa"):
            _finite(f"previous_trajectory.{f}", getattr(pt, f))
        if np.any(np.diff(pt.t) <= 0.0):
            raise RequestError("invalid_value", "previous_trajectory.t: must be strictly increasing")


def _sum_finite(values) -> bool:
    """True when every value is finite: NaN and inf survive a sum (a finite overflow only costs the slow check)."""
    return math.isfinite(sum(values))


# (lower, upper, lower bound exclusive) of the ranged fields, shared by the vectorised and the field-by-field check
_OBSTACLE_RANGES = {"v": (0.0, 100.0, False), "length": (0.0, 50.0, True), "width": (0.0, 10.0, True)}
_HYPOTHESIS_RANGES = {"probability": (0.0, 1.0, False), "dt": (0.0, 10.0, True)}
_OBSTACLE_FINITE = ("x", "y", "yaw", "a")


def _in_ranges(items, ranges: dict) -> bool:
    """All `items` have finite fields inside `ranges` (one array per field)."""
    for f, (lo, hi, strict) in ranges.items():
        col = np.array([getattr(it, f) for it in items], dtype=float)
        low_ok = col > lo if strict else col >= lo
        if not (np.isfinite(col).all() and low_ok.all() and (col <= hi).all()):
            return False
    return True


def _obstacles_plausible(obstacles) -> bool:
    """Every check of `_check_obstacles` at once (a few array operations instead of one call per number)."""
    scal = np.array([[getattr(ob, f) for f in _OBSTACLE_FINITE] for ob in obstacles], dtype=float)
    if not np.isfinite(scal).all() or not _in_ranges(obstacles, _OBSTACLE_RANGES):
        return False
    preds = [pr for ob in obstacles for pr in ob.predictions]
    if preds and not _in_ranges(preds, _HYPOTHESIS_RANGES):
        return False
    return all(
        pr.x
        and len(pr.x) == len(pr.y) == len(pr.yaw)
        and _sum_finite(pr.x)
        and _sum_finite(pr.y)
        and _sum_finite(pr.yaw)
        for pr in preds
    )


def _check_obstacles(obstacles) -> None:
    """Obstacles field by field, in order: RequestError naming the first problem."""
    for i, ob in enumerate(obstacles):
        for f in _OBSTACLE_FINITE:
            _range(f"obstacles[{i}].{f}", getattr(ob, f))
        for f, (lo, hi, strict) in _OBSTACLE_RANGES.items():
            _range(f"obstacles[{i}].{f}", getattr(ob, f), lo, hi, strict_lo=strict)
        for j, pr in enumerate(ob.predictions):
            name = f"obstacles[{i}].predictions[{j}]"
            for f, (lo, hi, strict) in _HYPOTHESIS_RANGES.items():
                _range(f"{name}.{f}", getattr(pr, f), lo, hi, strict_lo=strict)
            if not (len(pr.x) == len(pr.y) == len(pr.yaw)) or not pr.x:
                raise RequestError(
                    "invalid_value",
                    f"{name}: x, y, yaw must be non-empty and of equal length "
                    f"(got {len(pr.x)}, {len(pr.y)}, {len(pr.yaw)})",
                )
            for f in ("x", "y", "yaw"):
                _finite(f"{name}.{f}", getattr(pr, f))
