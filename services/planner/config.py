"""Settings of the planner service (`paas planner`), loaded by paas.config (env prefix PAAS_PLANNER_)."""

from __future__ import annotations

import dataclasses
from dataclasses import field

from paas import bus
from paas.config import about, at_least, each, instance_of, positive
from paas.log import LogLevel

SERVICE = "planner"


@dataclasses.dataclass(frozen=True)
class PlannerServiceConfig:
    """What the Zenoh adapter needs; the planner's own parameters live in services.planner.core."""

    connect: list[str] = field(
        default_factory=list,
        metadata=about(
            f"router endpoints (empty: ${bus.CONNECT_ENV} or {bus.DEFAULT_CONNECT})", each(bus.check_endpoint)
        ),
    )
    instance: str = field(
        default_factory=bus.default_instance,
        metadata=about("replica id, in the liveliness key and in every reply's served_by", instance_of(SERVICE)),
    )
    connect_timeout: float = field(
        default=0.0, metadata=about("seconds to keep retrying the router at start-up (0: fail at once)", at_least(0.0))
    )
    log_level: LogLevel = field(default="info", metadata=about("log level"))
    stats_interval: float = field(default=10.0, metadata=about("seconds between served-count log lines", positive))
    queue_size: int = field(default=64, metadata=about("queued requests before replying 'overloaded'", at_least(1)))
