"""Settings of the simulator service (`paas simulator`), loaded by paas.config (env prefix PAAS_SIMULATOR_)."""

from __future__ import annotations

import dataclasses
from dataclasses import field

from paas.config import about, at_least, connect_field, connect_timeout_field, instance_field, positive, session_field
from paas.log import LogLevel

SERVICE = "simulator"


@dataclasses.dataclass(frozen=True, kw_only=True)
class SimulatorConfig:
    """One scenario run served on one session."""

    scenario: str = field(metadata=about("scenario file (YAML), e.g. scenarios/red_light_queue.yaml"))
    session: str = session_field("session id (keys paas/session/<id>/...)")
    seed: int | None = field(default=None, metadata=about("random seed (default: the scenario's first seed)"))
    connect: list[str] = connect_field()
    instance: str = instance_field(SERVICE)
    connect_timeout: float = connect_timeout_field()
    lockstep: bool = field(default=True, metadata=about("wait for the agent's answer to each tick (else real time)"))
    agent_deadline_s: float = field(
        default=2.0,
        metadata=about(
            "lockstep: wall seconds to wait for a tick's answer (0: wait forever), then count it late", at_least(0.0)
        ),
    )
    prestep_after_s: float = field(
        default=0.002,
        metadata=about(
            "lockstep: when a tick's answer has not come within this (wall s), step the NPCs and pedestrians while "
            "waiting on (World.prestep: the same states); a quick answer (a held plan) finds the simulator free",
            at_least(0.0),
        ),
    )
    agent_service: str = field(default="pipeline", metadata=about("liveliness name of the agent to wait for"))
    startup_timeout_s: float = field(
        default=60.0, metadata=about("wait this long for the agent's liveliness token before starting", positive)
    )
    realtime_factor: float = field(default=1.0, metadata=about("real-time mode: sim seconds per wall second", positive))
    metrics_period_s: float = field(default=1.0, metadata=about("sim seconds between running metrics", positive))
    results: str = field(default="", metadata=about("write the final metrics as JSON to this file (empty: don't)"))
    lidar: bool = field(
        default=False, metadata=about("publish LiDAR sweeps (32 channels, 10 Hz, ~0.7 MB each) on session_lidar")
    )
    camera: bool = field(
        default=False, metadata=about("publish front-camera images (1280x720 JPEG, 10 Hz) on session_camera")
    )
    log_level: LogLevel = field(default="info", metadata=about("log level"))
