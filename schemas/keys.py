"""The one registry of Zenoh key expressions. No key literal appears anywhere else.

Layout:
  paas/planner/plan                      queryable: PlanRequest -> PlanReply
  paas/bench/floor                       queryable of `paas bench planner`'s Zenoh floor (bytes -> bytes)
  paas/alive/<service>/<instance>        liveliness token of every running service
  paas/session/<id>/...                  one simulation session (clock, map, ground truth, ...)
"""

from __future__ import annotations

import re

ROOT = "paas"

PLANNER_PLAN = f"{ROOT}/planner/plan"
"""Queryable of every planner replica (declared identically, not `complete`)."""

BENCH_FLOOR = f"{ROOT}/bench/floor"
"""Queryable of the round-trip benchmark's floor server: waits a fixed time, answers fixed bytes."""

ALIVE_PREFIX = f"{ROOT}/alive"
ALIVE_ALL = f"{ALIVE_PREFIX}/**"

SESSION_PREFIX = f"{ROOT}/session"

_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _chunk(value: str, what: str) -> str:
    """Validate one key chunk: no '/', '*', '$', '?', '#' or empty names."""
    if not _CHUNK.match(value):
        raise ValueError(f"invalid {what} {value!r}: use letters, digits, '_', '-', '.'")
    return value


def alive(service: str, instance: str) -> str:
    """Liveliness token key of one service instance."""
    return f"{ALIVE_PREFIX}/{_chunk(service, 'service name')}/{_chunk(instance, 'instance id')}"


def alive_of(service: str) -> str:
    """Liveliness selector matching every instance of `service`."""
    return f"{ALIVE_PREFIX}/{_chunk(service, 'service name')}/*"


def session(session_id: str, *path: str) -> str:
    """Key below one simulation session's namespace, e.g. session('s1', 'clock')."""
    parts = [SESSION_PREFIX, _chunk(session_id, "session id"), *(_chunk(p, "key part") for p in path)]
    return "/".join(parts)


SESSION_ALL = f"{SESSION_PREFIX}/**"
"""Everything of every session (what the recorder subscribes to)."""


def session_all(session_id: str) -> str:
    """Every key of one session."""
    return f"{SESSION_PREFIX}/{_chunk(session_id, 'session id')}/**"


# Channels of a session (schemas/session.py has their messages).
def session_clock(session_id: str) -> str:
    """Tick: the sim clock, once per step."""
    return session(session_id, "clock")


def session_ground_truth(session_id: str) -> str:
    """GroundTruth: ego, actors, traffic lights every tick."""
    return session(session_id, "ground_truth")


def session_route(session_id: str) -> str:
    """Route: published at start and served as a queryable."""
    return session(session_id, "route")


def session_map(session_id: str) -> str:
    """Queryable: MapRequest -> MapReply with the OpenDRIVE text."""
    return session(session_id, "map")


def session_metrics(session_id: str) -> str:
    """Metrics: running and final Leaderboard scores."""
    return session(session_id, "metrics")


def session_agent_trajectory(session_id: str) -> str:
    """AgentCommand: the agent's trajectory for a tick."""
    return session(session_id, "agent", "trajectory")


def session_planner_request(session_id: str) -> str:
    """PlanRequest the pipeline sent to the planner (recorded for replays)."""
    return session(session_id, "planner", "request")


def session_planner_reply(session_id: str) -> str:
    """PlanReply the planner answered (recorded for replays)."""
    return session(session_id, "planner", "reply")


def session_predictions(session_id: str) -> str:
    """PredictionSet: per-object hypotheses every frame (the prediction service)."""
    return session(session_id, "predictions")


# Perception channels (schemas/perception.py has their messages).
def session_lidar(session_id: str) -> str:
    """LidarSweep: one full LiDAR rotation (the simulator's sensor), 10 Hz."""
    return session(session_id, "sensors", "lidar")


def session_detections(session_id: str) -> str:
    """Detections: objects found in one sweep, body frame (the perception service)."""
    return session(session_id, "perception", "detections")


def session_tracks(session_id: str) -> str:
    """TrackedObjects: tracked moving objects S_mo, map frame (the perception service)."""
    return session(session_id, "perception", "tracks")


# Camera channels (schemas/camera.py has their messages).
def session_camera(session_id: str) -> str:
    """CameraImage: the simulator's front RGB camera (JPEG by default), 10 Hz."""
    return session(session_id, "sensors", "camera")


def session_light_observations(session_id: str) -> str:
    """LightObservations: the ego's traffic-light state at the next junction, Z_ego (the perception service)."""
    return session(session_id, "perception", "lights")


# Navigation sensors and the localization estimate (schemas/navigation.py has their messages).
def session_gnss(session_id: str) -> str:
    """GnssFix: the simulator's GNSS (10 Hz by default)."""
    return session(session_id, "sensors", "gnss")


def session_imu(session_id: str) -> str:
    """ImuSample: accelerometer, gyroscope and compass (20 Hz by default)."""
    return session(session_id, "sensors", "imu")


def session_speedometer(session_id: str) -> str:
    """SpeedSample: the speedometer."""
    return session(session_id, "sensors", "speedometer")


def session_ego_estimate(session_id: str) -> str:
    """EgoEstimate: the localization service's ego state with covariance, at the IMU rate."""
    return session(session_id, "localization", "estimate")
