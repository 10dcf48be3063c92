"""Planner wire contract v1: `PlanRequest` in, `PlanReply` out, on key `paas/planner/plan`.

Units are SI (m, s, rad, m/s, m/s^2, 1/m) and positions are in the map frame
(right-handed, x east, y north, yaw counter-clockwise from +x) unless a field says
otherwise. Field names are the public API; extra fields are ignored on decode.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from schemas.common import SCHEMA_VERSION, ErrorInfo, Status, Struct

M = msgspec.Meta

# Limits of one request; beyond them the reply is an error with code `too_large`.
MAX_MESSAGE_BYTES = 4 * 1024 * 1024
MAX_PATH_POINTS = 10_000
MAX_OBSTACLES = 512
MAX_HYPOTHESES = 8
MAX_PREDICTION_SAMPLES = 2_000

ObstacleKind = Literal["vehicle", "pedestrian", "cyclist", "static"]
# Stop kinds: red_light and stop_sign always hold; yellow_light and crosswalk (a pedestrian on or due at a crosswalk
# on the path) hold only while the ego can still stop comfortably, and are dropped once it is committed; goal holds.
StopKind = Literal["red_light", "yellow_light", "stop_sign", "goal", "crosswalk"]
Mode = Literal["velocity_keeping", "following", "stopping", "merging", "emergency_stop"]
MODES: tuple[str, ...] = Mode.__args__  # type: ignore[attr-defined]

RejectReason = Literal[
    "lon_jerk",  # |s'''| > J_max (m/s^3)
    "lat_jerk",  # |d'''| > J_max (m/s^3)
    "accel",  # |a| > a_max (m/s^2)
    "reversing",  # s' < 0: the trajectory would back up
    "speed",  # v > v_max (m/s)
    "curvature",  # |kappa| > kappa_max (1/m)
    "lat_accel",  # v^2 |kappa| > a_lat_max (m/s^2)
    "off_road",  # a vehicle edge leaves the road bounds
    "stop_point",  # the front bumper passes an active stop point
    "lead_gap",  # gap to a lead vehicle below D0 + tau * s'
    "collision",  # space-time overlap with a hard obstacle hypothesis; also counted as `collision:<id>`
]
REJECT_REASONS: tuple[str, ...] = RejectReason.__args__  # type: ignore[attr-defined]

CostTerm = Literal[
    "total",  # k_lat * lateral + k_lon * longitudinal + collision_risk
    "lateral",  # C_d = k_j J_d + k_t T + k_d d_j^2
    "longitudinal",  # C_s or C_v of the candidate's mode
    "lat_jerk",  # k_j J_d
    "lon_jerk",  # k_j J_s
    "time",  # k_t T (once per polynomial, lateral + longitudinal)
    "lat_offset",  # k_d d_j^2
    "distance_deviation",  # k_s (s_d - s_j)^2 (stopping, following, merging)
    "speed_deviation",  # k_v (s'_d - s'_j)^2 (velocity keeping)
    "progress",  # k_p (s'_d - mean s')^2: progress a target-point mode gives up (extension of the paper)
    "collision_risk",  # sum of probability-weighted overlaps with unlikely hypotheses
]
COST_TERMS: tuple[str, ...] = CostTerm.__args__  # type: ignore[attr-defined]


class EgoState(Struct, kw_only=True):
    """The ego vehicle at `stamp`: box centre pose and motion."""

    x: Annotated[float, M(description="box centre x, m (map frame)")]
    y: Annotated[float, M(description="box centre y, m (map frame)")]
    yaw: Annotated[float, M(description="heading, rad, counter-clockwise from +x")]
    v: Annotated[float, M(description="speed along yaw, m/s, >= 0")]
    a: Annotated[float, M(description="acceleration along yaw, m/s^2")] = 0.0
    kappa: Annotated[float | None, M(description="path curvature, 1/m; 0 when absent")] = None
    length: Annotated[float, M(description="box length, m")] = 4.5
    width: Annotated[float, M(description="box width, m")] = 1.8


class Polyline(Struct, kw_only=True):
    """A 2-D polyline in the map frame (m); `x` and `y` have the same length."""

    x: list[float]
    y: list[float]


class RoadBounds(Struct, kw_only=True):
    """Drivable lateral bounds relative to the reference path (m): left > 0, right < 0.

    A scalar holds for the whole path, an array gives one value per path point.
    The vehicle's edges (not its centre) must stay inside.
    """

    left: float | list[float]
    right: float | list[float]


class Prediction(Struct, kw_only=True):
    """One hypothesis of an obstacle's future: box centre poses every `dt` seconds, sample 0 at `stamp`."""

    probability: Annotated[float, M(description="probability of this hypothesis, 0..1")]
    dt: Annotated[float, M(description="sample spacing, s, > 0")]
    x: list[float]
    y: list[float]
    yaw: list[float]


class Obstacle(Struct, kw_only=True):
    """Another road user or a static object at `stamp`."""

    id: str | int
    kind: ObstacleKind
    x: Annotated[float, M(description="box centre x, m")]
    y: Annotated[float, M(description="box centre y, m")]
    yaw: Annotated[float, M(description="heading, rad")]
    v: Annotated[float, M(description="speed along yaw, m/s, >= 0 (0 for static)")] = 0.0
    a: Annotated[float, M(description="acceleration along yaw, m/s^2 (informative)")] = 0.0
    length: Annotated[float, M(description="box length, m")] = 4.5
    width: Annotated[float, M(description="box width, m")] = 1.8
    predictions: list[Prediction] = []


class StopPoint(Struct, kw_only=True):
    """A point the ego's front bumper must not pass; projected onto the reference path."""

    x: Annotated[float, M(description="m")]
    y: Annotated[float, M(description="m")]
    kind: StopKind


class TargetLane(Struct, kw_only=True):
    """A lane to merge into, as a lateral offset of its centre from the reference path (extension of v1)."""

    d: Annotated[float, M(description="lateral offset of the target lane's centre, m (left > 0)")]
    width: Annotated[float, M(description="target lane width, m")] = 3.5


class Trajectory(Struct, kw_only=True):
    """A timed trajectory of the ego's box centre; `t` is relative to `stamp`, uniform spacing."""

    t: list[float]
    x: list[float]
    y: list[float]
    yaw: list[float]
    v: list[float]
    a: list[float]
    kappa: list[float]
    stamp: Annotated[float | None, M(description="time of t = 0, s; required in previous_trajectory")] = None
    stitched: bool = False


class PlanOptions(Struct, kw_only=True):
    """Sampling and budget options; every field optional, defaults are the paper's."""

    dt: Annotated[float, M(description="trajectory sample spacing, s")] = 0.1
    horizon: Annotated[float, M(description="common horizon every candidate covers, s")] = 5.0
    horizons: Annotated[list[float], M(description="terminal times T_i, s")] = msgspec.field(
        default_factory=lambda: [4.0, 4.2, 4.4, 4.6, 4.8, 5.0]
    )
    lateral_offsets: Annotated[list[float], M(description="terminal d_j, m, absolute")] = msgspec.field(
        default_factory=lambda: [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0]
    )
    speed_offsets: Annotated[list[float], M(description="terminal speed offsets, m/s")] = msgspec.field(
        default_factory=lambda: [-5.52, -4.14, -2.76, -1.38, 0.0, 1.38, 2.76, 4.14, 5.52]
    )
    stop_offsets: Annotated[list[float], M(description="Delta s_j before the target point, m")] = msgspec.field(
        default_factory=lambda: [0.0, 1.0, 2.0]
    )
    return_candidates: bool = False
    deadline_ms: Annotated[float, M(description="compute budget from receipt, ms")] = 100.0
    collision_check: Annotated[
        Literal["full", "lazy"],
        M(
            description="full: every candidate checked against every hypothesis; lazy: feasible candidates checked "
            "in order of cost until the cheapest collision-free one is certain (the same selection; collision "
            "counts in stats then cover the checked candidates only; ignored with return_candidates)"
        ),
    ] = "full"


class PlanRequest(Struct, kw_only=True):
    """A planning query: ego state, reference path, road, obstacles and stops at `stamp`."""

    version: int = SCHEMA_VERSION
    request_id: str
    stamp: Annotated[float, M(description="time the ego state is valid, s (sim time in the closed loop)")]
    ego: EgoState
    reference_path: Polyline
    road: RoadBounds
    desired_speed: Annotated[float, M(description="m/s, >= 0")]
    obstacles: list[Obstacle] = []
    stops: list[StopPoint] = []
    style: Annotated[float, M(description="driving style, 0 cautious .. 1 sporty")] = 0.5
    previous_trajectory: Trajectory | None = None
    target_lane: TargetLane | None = None
    options: PlanOptions = msgspec.field(default_factory=PlanOptions)


class PlanStats(Struct, kw_only=True):
    """Explainability: what was sampled, what survived, why the rest was rejected, how long it took."""

    candidates: int = 0
    per_mode: dict[str, int] = {}
    feasible: int = 0
    collision_free: int = 0
    rejected: dict[str, int] = {}
    compute_ms: Annotated[float, M(description="time from receipt to reply, ms")] = 0.0
    deadline_ms: float = 0.0
    deadline_exceeded: bool = False
    stitched: bool = False
    stage_ms: Annotated[dict[str, float], M(description="compute time per planning stage, ms")] = {}
    skipped_offsets: Annotated[int, M(description="lateral offsets not sampled where 1 - kappa d < 0.2")] = 0
    collision_unchecked: Annotated[
        int, M(description="feasible candidates a lazy collision check never had to check (0 for a full check)")
    ] = 0
    lead_id: str | int | None = None
    followers: Annotated[
        list[str], M(description="ids of vehicles behind in the ego's lane, left to keep their gap")
    ] = []
    active_stop: Annotated[float | None, M(description="distance from the front bumper to the active stop, m")] = None
    start_overlaps: Annotated[
        dict[str, int],
        M(
            description="obstacles already inside the ego's clearance envelope at t = 0 (capsules of the disks plus "
            "margin overlap), id -> candidates whose contact with them was tolerated: unbroken since t = 0 and never "
            "deeper than at t = 0; a new or deeper contact is a collision"
        ),
    ] = {}


class CandidateInfo(Struct, kw_only=True):
    """One sampled candidate, returned when `options.return_candidates` is true."""

    mode: Mode
    T: Annotated[float, M(description="terminal time, s")]
    d: Annotated[float, M(description="terminal lateral offset, m")]
    x: list[float]
    y: list[float]
    v: list[float]
    cost: float
    feasible: bool
    reason: str | None = None


class PlanReply(Struct, kw_only=True):
    """The planner's answer; always carries `status`, and `error` when status is `error`."""

    version: int = SCHEMA_VERSION
    request_id: str = ""
    stamp: float = 0.0
    status: Status = "ok"
    error: ErrorInfo | None = None
    mode: Mode | None = None
    trajectory: Trajectory | None = None
    cost: dict[str, float] = {}
    stats: PlanStats = msgspec.field(default_factory=PlanStats)
    candidates: list[CandidateInfo] | None = None
    served_by: Annotated[str, M(description="instance id of the replica that answered")] = ""
