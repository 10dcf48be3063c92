"""Simulation session contract v1: what the simulator publishes and what the agent sends back.

All keys live under `paas/session/<id>/...` (see schemas/keys.py). Times are sim time in seconds
from the session start (`stamp`); the tick is 0.05 s (the Leaderboard's 20 Hz). Positions are in
the map frame (OpenDRIVE: right-handed, x east, y north, yaw counter-clockwise from +x); see
schemas/FRAMES.md. SI units throughout.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from schemas.common import SCHEMA_VERSION, ErrorInfo, Status, Struct
from schemas.planner import Mode, Prediction, Trajectory

M = msgspec.Meta

ActorKind = Literal["vehicle", "pedestrian", "cyclist", "static"]
LightState = Literal["red", "yellow", "green", "off"]
SessionState = Literal["starting", "running", "finished"]
RouteEnd = Literal["running", "completed", "deviated", "blocked", "timeout", "collision_stop", "aborted"]
InfractionKind = Literal[
    "collision_pedestrian",
    "collision_vehicle",
    "collision_layout",
    "red_light",
    "stop_sign",
    "outside_route_lanes",
    "route_deviation",
    "agent_blocked",
    "route_timeout",
]
INFRACTION_KINDS: tuple[str, ...] = InfractionKind.__args__  # type: ignore[attr-defined]


class Tick(Struct, kw_only=True):
    """The session clock: published once per simulated step on `.../clock`."""

    version: int = SCHEMA_VERSION
    session: str
    tick: Annotated[int, M(description="step index, 0 at the session start")]
    stamp: Annotated[float, M(description="sim time, s")]
    dt: Annotated[float, M(description="step length, s (0.05)")] = 0.05
    state: SessionState = "running"
    lockstep: bool = True


class EgoTruth(Struct, kw_only=True):
    """The ego's true state (ground truth: for the scorer, and the agent until localization runs)."""

    x: Annotated[float, M(description="box centre x, m")]
    y: Annotated[float, M(description="box centre y, m")]
    yaw: Annotated[float, M(description="rad")]
    v: Annotated[float, M(description="speed, m/s")]
    a: Annotated[float, M(description="longitudinal acceleration, m/s^2")] = 0.0
    kappa: Annotated[float, M(description="path curvature, 1/m")] = 0.0
    steer: Annotated[float, M(description="front wheel angle, rad")] = 0.0
    length: Annotated[float, M(description="m")] = 4.5
    width: Annotated[float, M(description="m")] = 1.8


class Actor(Struct, kw_only=True):
    """Another road user or prop: box centre pose, motion and size (ground truth)."""

    id: str
    kind: ActorKind
    x: Annotated[float, M(description="box centre x, m")]
    y: Annotated[float, M(description="box centre y, m")]
    yaw: Annotated[float, M(description="rad")]
    v: Annotated[float, M(description="speed along yaw, m/s")] = 0.0
    a: Annotated[float, M(description="acceleration along yaw, m/s^2")] = 0.0
    length: Annotated[float, M(description="m")] = 4.5
    width: Annotated[float, M(description="m")] = 1.8
    height: Annotated[float, M(description="m")] = 1.5


class TrafficLight(Struct, kw_only=True):
    """One traffic light: its OpenDRIVE signal id, state, and the stop line it governs."""

    id: str
    state: LightState
    x: Annotated[float, M(description="signal position x, m")]
    y: Annotated[float, M(description="signal position y, m")]
    stop_x: Annotated[list[float], M(description="stop-line points (one per controlled lane), x, m")] = []
    stop_y: Annotated[list[float], M(description="stop-line points, y, m")] = []
    lanes: Annotated[list[str], M(description="controlled lanes as 'road:section:lane'")] = []


class GroundTruth(Struct, kw_only=True):
    """The world at `stamp`, published every tick on `.../ground_truth`."""

    version: int = SCHEMA_VERSION
    session: str
    tick: int
    stamp: Annotated[float, M(description="sim time, s")]
    ego: EgoTruth
    actors: list[Actor] = []
    traffic_lights: list[TrafficLight] = []


class Route(Struct, kw_only=True):
    """The global plan handed to the agent (as the Leaderboard does): a dense polyline and its lanes."""

    version: int = SCHEMA_VERSION
    session: str
    town: str
    x: list[float]
    y: list[float]
    lanes: Annotated[list[str], M(description="lane of each point as 'road:section:lane'")] = []
    width: Annotated[list[float], M(description="lane width at each point, m")] = []
    speed_limit: Annotated[list[float], M(description="speed limit at each point, m/s")] = []
    lane_change: Annotated[list[bool], M(description="point lies on a lane change")] = []
    length: Annotated[float, M(description="route length, m")] = 0.0


class MapRequest(Struct, kw_only=True):
    """Query payload of `.../map` (may be empty)."""

    version: int = SCHEMA_VERSION


class MapReply(Struct, kw_only=True):
    """The session's OpenDRIVE map, as CARLA's MAPS track hands it over."""

    version: int = SCHEMA_VERSION
    status: Status = "ok"
    error: ErrorInfo | None = None
    town: str = ""
    xodr: Annotated[str, M(description="the .xodr file's text")] = ""


class AgentCommand(Struct, kw_only=True):
    """The agent's answer for one tick on `.../agent/trajectory`: the trajectory the ego should follow."""

    version: int = SCHEMA_VERSION
    session: str
    tick: Annotated[int, M(description="the tick whose inputs this answers")]
    stamp: Annotated[float, M(description="sim time the trajectory starts at, s")]
    trajectory: Trajectory
    status: Status = "ok"
    mode: Mode | None = None
    source: Annotated[str, M(description="who planned it: 'planner', 'baseline', ...")] = "planner"
    note: str = ""
    hold_ticks: Annotated[
        int,
        M(
            ge=0,
            description="this command also answers the next hold_ticks ticks (the agent holds its plan until "
            "its next replan and sends nothing for them): a lockstep simulator steps them without waiting",
        ),
    ] = 0


class Infraction(Struct, kw_only=True):
    """One infraction as the Leaderboard records it."""

    kind: InfractionKind
    stamp: Annotated[float, M(description="sim time, s")]
    x: float
    y: float
    actor: str | None = None
    penalty: Annotated[float, M(description="multiplicative penalty factor of this infraction")] = 1.0
    detail: str = ""


class Metrics(Struct, kw_only=True):
    """Running and final scores of the route (CARLA Leaderboard 1.0 rules), on `.../metrics`."""

    version: int = SCHEMA_VERSION
    session: str
    scenario: str
    seed: int
    stamp: float
    route_completion: Annotated[float, M(description="percent of the route driven, 0..100")] = 0.0
    infraction_penalty: Annotated[float, M(description="product of the penalty factors, 0..1")] = 1.0
    driving_score: Annotated[float, M(description="route_completion * infraction_penalty, percent")] = 0.0
    route_length: Annotated[float, M(description="m")] = 0.0
    distance_driven: Annotated[float, M(description="m along the route")] = 0.0
    end: RouteEnd = "running"
    infractions: list[Infraction] = []
    late_ticks: Annotated[int, M(description="ticks whose agent answer missed the deadline")] = 0
    sim_time: Annotated[float, M(description="s")] = 0.0
    wall_time: Annotated[float, M(description="s")] = 0.0


class ObjectPrediction(Struct, kw_only=True):
    """Hypotheses of one object, in the shape the plan request's `predictions` uses."""

    id: str
    kind: ActorKind
    predictions: list[Prediction]


class PredictionSet(Struct, kw_only=True):
    """Predicted futures of the objects of one frame, on `.../predictions`; sample 0 of each at `stamp`."""

    version: int = SCHEMA_VERSION
    session: str
    tick: int
    stamp: Annotated[float, M(description="sim time of the frame predicted from, s")]
    source: Annotated[str, M(description="'ground_truth' until perception exists, then 'perception'")] = "ground_truth"
    objects: list[ObjectPrediction] = []
    skipped: Annotated[dict[str, int], M(description="objects left out, by reason")] = {}
