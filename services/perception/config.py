"""Settings of the perception service (`paas perception`), loaded by paas.config (env prefix PAAS_PERCEPTION_)."""

from __future__ import annotations

import dataclasses
from dataclasses import field

from paas.config import (
    about,
    at_least,
    connect_field,
    connect_timeout_field,
    instance_field,
    positive,
    session_field,
    validator,
)
from paas.log import LogLevel
from services.perception.detector import DEFAULT_DETECTOR, DETECTORS

SERVICE = "perception"
POSE_SOURCES = ("auto", "ground_truth", "localization")


def _pose_source(value: str) -> None:
    if value not in POSE_SOURCES:
        raise ValueError(f"one of {', '.join(POSE_SOURCES)}")


def _detector(value: str) -> None:
    if value not in DETECTORS:
        raise ValueError(f"one of {', '.join(DETECTORS)}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class PerceptionConfig:
    """One session's perception service."""

    session: str = session_field()
    connect: list[str] = connect_field()
    instance: str = instance_field(SERVICE)
    connect_timeout: float = connect_timeout_field()
    lidar: bool = field(default=True, metadata=about("process LiDAR sweeps into detections and tracks"))
    camera: bool = field(default=True, metadata=about("process camera images into traffic-light states"))
    pose_source: str = field(
        default="auto",
        metadata=about(
            "ego pose for the map frame: ground_truth (the session's ground truth), localization (its estimate), "
            "or auto: the estimate as soon as estimates arrive or a localization service is alive, ground truth before",
            validator(_pose_source),
        ),
    )
    pose_wait_s: float = field(
        default=0.5, metadata=about("wait this long for the pose of a sweep's instant, s", positive)
    )
    max_range: float = field(default=70.0, metadata=about("detection range from the ego, m", positive))
    detector: str = field(
        default=DEFAULT_DETECTOR,
        metadata=about(
            "LiDAR detector: refined (the classical boxes re-scored and re-fitted by a point network, shipped weights), "
            "learned (PointPillars-style network, shipped weights) or classical (clustering + L-shape)",
            validator(_detector),
        ),
    )
    weights: str = field(
        default="",
        metadata=about("the refined or learned detector's weights (.npz + .json beside it; empty: the shipped ones)"),
    )
    confirm_hits: int = field(default=3, metadata=about("detections before a track is output", at_least(1)))
    max_misses: int = field(default=5, metadata=about("sweeps a confirmed track coasts without detection", at_least(0)))
    lights_weights: str = field(
        default="", metadata=about("traffic-light classifier weights stem (.npz + .json; empty: the shipped ones)")
    )
    threads: int = field(
        default=1,
        metadata=about(
            "torch and OpenCV threads (1: no thread pool spinning against the LiDAR worker and the simulator)",
            at_least(1),
        ),
    )
    map_timeout_s: float = field(default=5.0, metadata=about("timeout of one map / route query, s", positive))
    startup_timeout_s: float = field(
        default=60.0, metadata=about("camera: give up when no map and route came in this long, s", positive)
    )
    log_level: LogLevel = field(default="info", metadata=about("log level"))

    def validate(self) -> None:
        if not (self.lidar or self.camera):
            raise ValueError("lidar and camera are both off: nothing to perceive")
