"""Settings of `paas pipeline` (env prefix PAAS_PIPELINE_): the bus side plus the core's tuning (CoreConfig)."""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Literal

from paas.config import about, at_least, connect_field, instance_field, positive, session_field
from paas.log import LogLevel
from services.planner.pipeline.core import CoreConfig

SERVICE = "pipeline"


@dataclasses.dataclass(frozen=True, kw_only=True)
class PipelineConfig(CoreConfig):
    """What the adapter needs (session, router, timeouts); the inherited fields tune the core."""

    session: str = session_field("simulation session id (required)")
    connect: list[str] = connect_field()
    instance: str = instance_field(SERVICE)
    connect_timeout: float = field(
        default=0.0, metadata=about("seconds to keep retrying the router at start-up", at_least(0.0))
    )
    planner_timeout_s: float = field(
        default=0.3, metadata=about("wait this long for a plan reply, then brake", positive)
    )
    map_timeout_s: float = field(default=5.0, metadata=about("timeout of one map / route query, s", positive))
    startup_timeout_s: float = field(
        default=60.0, metadata=about("give up when no map and route came in this long", positive)
    )
    exit_when_finished: bool = field(
        default=True, metadata=about("stop when the session clock reports state 'finished'")
    )
    agent: Literal["planner", "baseline"] = field(
        default="planner", metadata=about("who plans: the lattice planner service, or the IDM lane-follower baseline")
    )
    ego_source: Literal["auto", "estimate", "ground_truth"] = field(
        default="auto",
        metadata=about(
            "ego state from the localization service's EgoEstimate, or GroundTruth.ego; auto: the estimate "
            "whenever a localization service is alive or estimates arrive"
        ),
    )
    estimate_wait_s: float = field(
        default=0.2,
        metadata=about("wait this long for the estimate of a frame's stamp, then use the newest", at_least(0.0)),
    )
    prediction_wait_s: float = field(
        default=0.1,
        metadata=about(
            "lockstep: wait this long for the prediction service's PredictionSet of a planned frame's stamp (once"
            " predictions arrive), then use the newest (0: never wait)",
            at_least(0.0),
        ),
    )
    objects_source: Literal["auto", "perception", "ground_truth"] = field(
        default="auto",
        metadata=about(
            "actors and traffic-light states from the perception service (tracks, camera light observations) or "
            "from GroundTruth; auto: perception whenever a perception service is alive or its outputs arrive"
        ),
    )
    perception_wait_s: float = field(
        default=0.3,
        metadata=about(
            "lockstep: when a sweep / image is due at a frame's stamp, wait this long for its perception outputs",
            at_least(0.0),
        ),
    )
    perception_max_age_s: float = field(
        default=0.5, metadata=about("perception outputs older than this (sim time) make the agent brake", positive)
    )
    perception_lights: bool = field(
        default=True, metadata=about("require the camera's light observations too (false: no camera, no lights)")
    )
    log_level: LogLevel = field(default="info", metadata=about("log level"))
    stats_interval: float = field(default=10.0, metadata=about("seconds between progress log lines", positive))
