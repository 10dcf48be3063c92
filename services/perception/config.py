"""Settings of the perception service (`paas perception`), loaded by paas.config (env prefix PAAS_PERCEPTION_)."""

from __future__ import annotations

import dataclasses
from dataclasses import field

from paas import bus
from paas.config import about, at_least, each, instance_of, positive, session_id, validator
from paas.log import LogLevel

SERVICE = "perception"
POSE_SOURCES = ("ground_truth", "localization")


def _pose_source(value: str) -> None:
    if value not in POSE_SOURCES:
        raise ValueError(f"one of {', '.join(POSE_SOURCES)}")


DETECTORS = ("learned", "classical")


def _detector(value: str) -> None:
    if value not in DETECTORS:
        raise ValueError(f"one of {', '.join(DETECTORS)}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class PerceptionConfig:
    """One session's perception service."""

    session: str = field(metadata=about("simulation session id", session_id()))
    connect: list[str] = field(
        default_factory=list,
        metadata=about(
            f"router endpoints (empty: ${bus.CONNECT_ENV} or {bus.DEFAULT_CONNECT})", each(bus.check_endpoint)
        ),
    )
    instance: str = field(default_factory=bus.default_instance, metadata=about("instance id", instance_of(SERVICE)))
    connect_timeout: float = field(default=10.0, metadata=about("seconds to keep retrying the router", at_least(0.0)))
    pose_source: str = field(
        default="ground_truth",
        metadata=about(
            "ego pose for the map frame: ground_truth (the session's ground truth) or localization (its estimate)",
            validator(_pose_source),
        ),
    )
    pose_wait_s: float = field(
        default=0.5, metadata=about("wait this long for the pose of a sweep's instant, s", positive)
    )
    max_range: float = field(default=70.0, metadata=about("detection range from the ego, m", positive))
    detector: str = field(
        default="classical",
        metadata=about(
            "LiDAR detector: learned (PointPillars-style network, shipped weights) or classical (clustering + L-shape)",
            validator(_detector),
        ),
    )
    weights: str = field(
        default="", metadata=about("learned detector weights (.npz + .json beside it; empty: the shipped ones)")
    )
    confirm_hits: int = field(default=3, metadata=about("detections before a track is output", at_least(1)))
    max_misses: int = field(default=5, metadata=about("sweeps a confirmed track coasts without detection", at_least(0)))
    log_level: LogLevel = field(default="info", metadata=about("log level"))
