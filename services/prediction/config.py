"""Settings of the prediction service (`paas prediction`), loaded by paas.config (env prefix PAAS_PREDICTION_)."""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Literal

from paas.config import about, connect_field, connect_timeout_field, instance_field, positive, session_field
from paas.log import LogLevel

SERVICE = "prediction"


@dataclasses.dataclass(frozen=True, kw_only=True)
class PredictionConfig:
    """One session's prediction service."""

    session: str = session_field()
    connect: list[str] = connect_field()
    instance: str = instance_field(SERVICE)
    connect_timeout: float = connect_timeout_field()
    horizon_s: float = field(default=5.0, metadata=about("prediction horizon, s", positive))
    dt_s: float = field(default=0.1, metadata=about("sample spacing, s (the planner's dt)", positive))
    map_timeout_s: float = field(default=5.0, metadata=about("timeout of the map query, s", positive))
    startup_timeout_s: float = field(default=60.0, metadata=about("give up when no map came in this long", positive))
    objects_source: Literal["auto", "perception", "ground_truth"] = field(
        default="auto",
        metadata=about(
            "objects from the perception service's tracks (lights from its camera observations) or from "
            "GroundTruth; auto: perception whenever a perception service is alive or its tracks arrive"
        ),
    )
    max_input_age_s: float = field(
        default=0.5, metadata=about("tracks older than this (sim time) are not predicted", positive)
    )
    skip_held_frames: bool = field(
        default=True,
        metadata=about(
            "do not predict the frame after a freshly planned command (the pipeline holds that plan for it and "
            "reads no predictions); turns itself off when the pipeline plans consecutive frames"
        ),
    )
    log_level: LogLevel = field(default="info", metadata=about("log level"))
