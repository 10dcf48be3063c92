"""Settings of the prediction service (`paas prediction`), loaded by paas.config (env prefix PAAS_PREDICTION_)."""

from __future__ import annotations

import dataclasses
from dataclasses import field

from paas import bus
from paas.config import about, at_least, each, instance_of, positive, session_id
from paas.log import LogLevel

SERVICE = "prediction"


@dataclasses.dataclass(frozen=True, kw_only=True)
class PredictionConfig:
    """One session's prediction service."""

    session: str = field(metadata=about("simulation session id", session_id()))
    connect: list[str] = field(
        default_factory=list,
        metadata=about(
            f"router endpoints (empty: ${bus.CONNECT_ENV} or {bus.DEFAULT_CONNECT})", each(bus.check_endpoint)
        ),
    )
    instance: str = field(default_factory=bus.default_instance, metadata=about("instance id", instance_of(SERVICE)))
    connect_timeout: float = field(default=10.0, metadata=about("seconds to keep retrying the router", at_least(0.0)))
    horizon_s: float = field(default=5.0, metadata=about("prediction horizon, s", positive))
    dt_s: float = field(default=0.1, metadata=about("sample spacing, s (the planner's dt)", positive))
    map_timeout_s: float = field(default=5.0, metadata=about("timeout of the map query, s", positive))
    startup_timeout_s: float = field(default=60.0, metadata=about("give up when no map came in this long", positive))
    log_level: LogLevel = field(default="info", metadata=about("log level"))
