"""Pipeline core: the world (map, route, GroundTruth) in, one `PlanRequest` per tick out. Pure: no Zenoh.

`PipelineCore(road_map, route, config).step(gt)` builds the request the planner answers; the Zenoh
adapter (services/planner/pipeline/service.py) only moves its inputs and outputs. What each field
of the request is made of, and why:

* **ego**: `GroundTruth.ego` (EgoTruth -> EgoState); `stamp = gt.stamp`, `request_id = "<session>-<tick>"`.
* **reference path**: the route's points from a little behind the ego (`path_behind_m`, so the ego
  projects inside) to `max(path_min_ahead_m, v * horizon * path_time_factor + path_margin_m)` ahead,
  re-anchored every tick on the ego's projection onto the route (kept monotone: the ego never moves
  back along the route), resampled every `path_spacing_m` on a grid fixed to the route (the same
  points tick after tick, which keeps the planner's spline and stitching stable) and extended straight
  past the route's end. Lane changes: the route blends from lane A to lane B over ~30 m; the reference
  instead stays on the centreline of the lane the ego is in (A) and offers B as `target_lane`
  {d, width} (the planner's merging mode), and switches to B once the ego's centre is closer to B's
  centreline than to A's, or at the latest `lane_change_deadline_m` past the start of the route's
  manoeuvre (default 0: where the route changes; None: never force it). A switch changes which lane
  the path follows between ticks (the ego's offset jumps by a lane width and the planner steers
  over); each path itself is continuous, never with a sideways step inside it.
* **road bounds** (arrays, one value per path point): the ego lane's edges widened by the adjacent
  driving lanes of the same direction (walked outward in the map's lane section). Opposite-direction
  lanes are NOT drivable, with one exception: where the ego's lane is the only one of its direction
  and a standing obstacle of a kind in `pass_kinds` (default: "static" props) overlaps it within
  `pass_lookahead_m` ahead, the oncoming driving lane directly to its left is added to the left
  bound from behind the ego up to `pass_return_m` past the obstacle, so the planner can pass it (its
  collision checks still guard against oncoming traffic), and the reference path swings round it
  (quintic ramps of max(`pass_ramp_m`, v * `pass_ramp_s`)) to run `pass_clearance_m` left of its side:
  the planner's lattice offsets are relative to the reference, and a pass planned at the smallest
  offset that just clears the obstacle's disks failed on the next replan once the perceived box
  moved a decimetre (every candidate then collided from its start). A vehicle counts after standing
  `parked_after_s` (standing: slower than `standing_speed` and within `standing_radius_m` of where it
  stopped, robust to a perceived car's speed jitter). Roads with a same-direction lane beside
  pass within it; a queue of stopped vehicles is never passed on the oncoming lane; junctions never
  open one.
* **stops**: red and yellow lights whose controlled lanes (TrafficLight.lanes) include a lane of the
  route ahead, at the light's stop-line point (TrafficLight.stop_x/stop_y; the entry of the controlled
  junction lane when absent); yellow goes as `yellow_light`, which the planner drops when it cannot
  stop comfortably. Stop signs (map signals type 206 with their controlled lanes) run a state machine
  per sign on the route: approach (a `stop_sign` stop at the line) -> waiting once the ego stands
  (v < `stop_speed`) within `stop_sign_near_m` of the line -> released after `stop_sign_wait_s` when
  no moving road user is within `conflict_radius_m` of the route's path through the junction (or
  standing on it), or after `stop_sign_give_up_s`. Crosswalks (map objects) the route crosses hold the
  ego 0.5 m before their entry while a pedestrian is on the route across them (within half the ego's
  width + `crosswalk_corridor_m`) or walking towards it and due within `crosswalk_clear_s`; sent as
  `crosswalk` (held when the planner can stop comfortably, dropped once committed). The `goal` stop
  sits just past the route's end (front bumper half a length + 1 m beyond it).
* **obstacles**: `GroundTruth.actors` within `obstacle_radius_m` that can come within
  `obstacle_clearance_m` of the band the candidates can occupy (road bounds + half the ego's diagonal)
  over the horizon (`_can_meet`), nearest first, constant velocity
  (no hypotheses) unless a prediction set is given and fresh (sim time, `max_prediction_age_s`); its
  samples are re-timed to start at the request's stamp.
* **desired speed**: min(the route's OpenDRIVE speed limit at the ego, `speed_cap`).
* **freshness**: ground truth older than `max_input_age_s` against the sim clock (`now`), or out of
  order, gives a `StaleInputs` marker instead of a request; an ego more than `max_route_offset_m` off
  the route gives `OffRoute`. The adapter turns either `SafeStop` into a braking AgentCommand
  (`fallback_command`, status "fallback").
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import field

import numpy as np
from scipy.spatial import cKDTree

from paas.config import about, at_least, positive
from paas.maps import LaneKey, MapLane, RoadMap
from paas.maps import Route as MapRoute
from schemas.planner import (
    MAX_HYPOTHESES,
    MAX_OBSTACLES,
    MAX_PREDICTION_SAMPLES,
    EgoState,
    Obstacle,
    PlanOptions,
    PlanReply,
    PlanRequest,
    Polyline,
    Prediction,
    RoadBounds,
    StopPoint,
    TargetLane,
    Trajectory,
)
from schemas.session import Actor, AgentCommand, EgoTruth, GroundTruth, Route, TrafficLight

DEFAULT_LANE_WIDTH = 3.5  # m, where neither the route nor the map gives one
MIN_BOUND = 0.1  # m, smallest |road bound| sent (the planner wants left > 0 > right)
SIDE_LANE_MIN_W = 1.0  # m, a band wider than the ego's lane by less than this has no lane beside
RUN_FOREVER = 1e9  # m, the run of a lane beside that never ends along the route
STOP_BEHIND_TOLERANCE = 1.0  # m, a stop this far behind the front bumper still holds (as in the planner)
GOAL_OVERSHOOT_M = 1.0  # m, the goal stop lies this far past the route end plus half the ego length
LIGHT_STOPS = {"red": "red_light", "yellow": "yellow_light"}


# ----------------------------------------------------------------------------- configuration


@dataclasses.dataclass(frozen=True, kw_only=True)
class CoreConfig:
    """Tuning of the pipeline core (every field has a default; PipelineConfig adds the bus settings)."""

    speed_cap: float = field(
        default=13.9, metadata=about("scenario speed cap, m/s (desired = min(limit, cap))", at_least(0.0))
    )
    max_input_age_s: float = field(
        default=0.5, metadata=about("ground truth older than this (sim time) -> safe stop", positive)
    )
    max_prediction_age_s: float = field(
        default=0.3, metadata=about("predictions older than this are ignored, s", positive)
    )
    horizon_s: float = field(default=5.0, metadata=about("planning horizon sent in options.horizon, s", positive))
    deadline_ms: float = field(default=100.0, metadata=about("planner compute budget, options.deadline_ms", positive))
    replan_period_s: float = field(
        default=0.1,
        metadata=about(
            "replan this often (sim time); between replans the last plan is held (0: every tick)", at_least(0.0)
        ),
    )
    style: float = field(
        default=0.5, metadata=about("style", lambda v: None if 0.0 <= v <= 1.0 else "must be within 0..1")
    )
    path_min_ahead_m: float = field(default=60.0, metadata=about("reference path at least this far ahead, m", positive))
    path_time_factor: float = field(
        default=1.5, metadata=about("and v * horizon * this + path_margin_m ahead", positive)
    )
    path_margin_m: float = field(default=30.0, metadata=about("see path_time_factor, m", at_least(0.0)))
    path_behind_m: float = field(default=10.0, metadata=about("reference path behind the ego, m", at_least(0.0)))
    path_spacing_m: float = field(default=1.0, metadata=about("reference point spacing, m", positive))
    obstacle_radius_m: float = field(
        default=80.0, metadata=about("actors farther from the ego are left out, m", positive)
    )
    obstacle_clearance_m: float = field(
        default=3.0,
        metadata=about(
            "actors whose box stays this much farther than any candidate can reach over the horizon are left "
            "out (their motion over the horizon from their hypotheses or constant velocity), m",
            at_least(0.0),
        ),
    )
    pass_kinds: list[str] = field(
        default_factory=lambda: ["static"],
        metadata=about("actor kinds that, standing in the lane, open the opposite lane"),
    )
    pass_lookahead_m: float = field(
        default=40.0, metadata=about("blocking obstacles this far ahead count, m", positive)
    )
    parked_after_s: float = field(
        default=4.0, metadata=about("a vehicle standing this long with no stop ahead counts as parked, s", positive)
    )
    standing_speed: float = field(
        default=1.0,
        metadata=about(
            "an actor slower than this that stays within standing_radius_m stands (a perceived parked car's "
            "filtered speed jitters up to ~0.8 m/s while its box settles), m/s",
            positive,
        ),
    )
    standing_radius_m: float = field(
        default=1.0,
        metadata=about("a standing actor stays this near where it stopped (perceived boxes jitter), m", positive),
    )
    queue_gap_m: float = field(
        default=25.0, metadata=about("a standing vehicle this close before a stop is queued, not parked, m", positive)
    )
    pass_return_m: float = field(
        default=20.0, metadata=about("opposite lane offered this far past it, m", at_least(0.0))
    )
    pass_clearance_m: float = field(
        default=1.2,
        metadata=about(
            "while passing, the reference runs this far (side to side) left of the blocker: the planner's 3-disk "
            "model needs ~0.75 m between two 1.8 m wide boxes, the rest absorbs a perceived box's error, m",
            at_least(0.0),
        ),
    )
    pass_ramp_m: float = field(
        default=15.0,
        metadata=about("the reference shifts over at least this length before and after a blocker, m", positive),
    )
    crosswalk_corridor_m: float = field(
        default=0.75,
        metadata=about(
            "a pedestrian this near (beyond half the ego's width) the route across a crosswalk is on it, m",
            at_least(0.0),
        ),
    )
    crosswalk_clear_s: float = field(
        default=3.0,
        metadata=about(
            "the ego holds before a crosswalk while a pedestrian on it would reach its path within this (the time "
            "to cross it from a standstill), s",
            at_least(0.0),
        ),
    )
    crosswalk_release_s: float = field(
        default=1.0,
        metadata=about(
            "a crosswalk hold lasts this long after the last pedestrian stopped blocking (a walker briefly lost "
            "by the tracker next to another one must not release it), s",
            at_least(0.0),
        ),
    )
    pass_ramp_s: float = field(
        default=3.0,
        metadata=about(
            "and over at least the ego's speed times this, when the pass opens (gentle at speed), s", positive
        ),
    )
    stop_speed: float = field(default=0.1, metadata=about("below this speed the ego counts as stopped, m/s", positive))
    stop_sign_near_m: float = field(
        default=5.0, metadata=about("front bumper within this of the line: at it, m", positive)
    )
    stop_sign_wait_s: float = field(
        default=1.0, metadata=about("standstill at a stop sign before going, s", at_least(0.0))
    )
    stop_sign_give_up_s: float = field(
        default=30.0, metadata=about("go anyway after this wait (0: never), s", at_least(0.0))
    )
    conflict_radius_m: float = field(
        default=10.0, metadata=about("moving actors this near the junction path block", positive)
    )
    relocalize_m: float = field(
        default=8.0, metadata=about("ego this far from the route window: search it all, m", positive)
    )
    max_route_offset_m: float = field(
        default=10.0, metadata=about("ego farther from the route -> safe stop, m", positive)
    )
    fallback_decel: float = field(default=4.0, metadata=about("deceleration of the braking fallback, m/s^2", positive))
    side_lane_min_run_m: float = field(
        default=30.0,
        metadata=about(
            "a same-direction lane beside the ego's is drivable only where it runs on at least this far along the "
            "route (not into its end: a turn lane at a junction, a lane that stops), unless the route changes into it "
            "or the ego is in it; 0 offers every lane beside, m",
            at_least(0.0),
        ),
    )
    lane_change_deadline_m: float | None = field(
        default=0.0,
        metadata=about(
            "switch the reference to the target lane this far past the start of the route's lane-change "
            "manoeuvre even if the ego has not merged (None: only once the ego is in the new lane)"
        ),
    )


# ----------------------------------------------------------------------------- safe-stop markers


@dataclasses.dataclass(frozen=True)
class SafeStop:
    """No request this tick: the adapter must send a braking AgentCommand (status "fallback")."""

    reason: str
    detail: str
    tick: int
    stamp: float
    ego: EgoTruth


@dataclasses.dataclass(frozen=True)
class StaleInputs(SafeStop):
    """The ground truth is older than `max_input_age_s` against the sim clock, or out of order."""


@dataclasses.dataclass(frozen=True)
class OffRoute(SafeStop):
    """The ego is farther than `max_route_offset_m` from the route: no sensible reference path."""


# ----------------------------------------------------------------------------- helpers


def to_session_route(route: MapRoute, session: str, town: str) -> Route:
    """A paas.maps route as the session's Route message (lanes as 'road:section:lane' per point)."""
    keys_ = [route.lanes[int(i)] for i in route.lane_index]
    return Route(
        session=session,
        town=town,
        x=[float(v) for v in route.x],
        y=[float(v) for v in route.y],
        lanes=[k.name for k in keys_],
        width=[float(v) for v in route.width],
        speed_limit=[float(v) for v in route.speed_limit],
        lane_change=[bool(v) for v in route.lane_change],
        length=route.length,
    )


def braking_trajectory(ego: EgoTruth | EgoState, stamp: float, *, decel: float, horizon: float = 5.0, dt: float = 0.1):
    """Brake at `decel` to a standstill, holding the ego's current curvature (the wheel where it is)."""
    t = dt * np.arange(round(horizon / dt) + 1)
    v0 = max(float(ego.v), 0.0)
    t_stop = v0 / decel
    v = np.maximum(v0 - decel * t, 0.0)
    s = np.where(t < t_stop, v0 * t - 0.5 * decel * t**2, 0.5 * v0 * t_stop)
    kappa = float(np.clip(ego.kappa or 0.0, -0.2, 0.2))
    yaw = ego.yaw + kappa * s
    if abs(kappa) > 1e-6:
        x = ego.x + (np.sin(yaw) - math.sin(ego.yaw)) / kappa
        y = ego.y - (np.cos(yaw) - math.cos(ego.yaw)) / kappa
    else:
        x = ego.x + s * math.cos(ego.yaw)
        y = ego.y + s * math.sin(ego.yaw)
    return Trajectory(
        t=t.tolist(),
        x=x.tolist(),
        y=y.tolist(),
        yaw=np.arctan2(np.sin(yaw), np.cos(yaw)).tolist(),
        v=v.tolist(),
        a=np.where(v > 0.0, -decel, 0.0).tolist(),
        kappa=np.full(t.size, kappa).tolist(),
        stamp=stamp,
    )


def fallback_command(
    session: str, tick: int, stamp: float, ego: EgoTruth | EgoState, note: str, *, decel: float
) -> AgentCommand:
    """The braking AgentCommand sent when there is no plan (stale inputs, planner failure or timeout)."""
    return AgentCommand(
        session=session,
        tick=tick,
        stamp=stamp,
        trajectory=braking_trajectory(ego, stamp, decel=decel),
        status="fallback",
        mode="emergency_stop",
        source="pipeline",
        note=note,
    )


def _hold_invalid(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Replace invalid entries by the nearest valid one (forward, then backward); zeros if none is valid."""
    if not valid.any():
        return np.zeros_like(values)
    idx = np.where(valid, np.arange(values.size), 0)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.argmax(valid))
    idx[:first] = first
    return values[idx]


def _project_onto_lane(lane: MapLane, px: np.ndarray, py: np.ndarray):
    """Projection of points onto a lane centreline: (fractional sample index, foot x, y, valid).

    `valid` is False where the point lies beyond either end of the lane (the foot is clamped there).
    """
    n = len(lane.x)
    tree = cKDTree(np.column_stack([lane.x, lane.y]))
    _, j = tree.query(np.column_stack([px, py]))
    best_u = np.zeros(px.size)
    best_d = np.full(px.size, np.inf)
    raw_t = np.zeros(px.size)
    seg_of = np.zeros(px.size, dtype=int)
    for seg in (np.clip(j - 1, 0, n - 2), np.clip(j, 0, n - 2)):
        ax, ay = lane.x[seg], lane.y[seg]
        dx, dy = lane.x[seg + 1] - ax, lane.y[seg + 1] - ay
        l2 = np.maximum(dx * dx + dy * dy, 1e-12)
        t = ((px - ax) * dx + (py - ay) * dy) / l2
        tc = np.clip(t, 0.0, 1.0)
        d = np.hypot(px - (ax + tc * dx), py - (ay + tc * dy))
        better = d < best_d
        best_d = np.where(better, d, best_d)
        best_u = np.where(better, seg + tc, best_u)
        raw_t = np.where(better, t, raw_t)
        seg_of = np.where(better, seg, seg_of)
    seg_len = np.hypot(np.diff(lane.x), np.diff(lane.y))[seg_of]
    beyond = 0.3 / np.maximum(seg_len, 1e-6)
    valid = ~(((seg_of == 0) & (raw_t < -beyond)) | ((seg_of == n - 2) & (raw_t > 1.0 + beyond)))
    idx = np.arange(n)
    return best_u, np.interp(best_u, idx, lane.x), np.interp(best_u, idx, lane.y), valid


def _side_lanes(road_map: RoadMap, key: LaneKey, lane: MapLane, direction: int):
    """Same-direction driving lanes next to `key` towards +t (direction 1) or -t (-1), and the lane that ends the walk."""
    found: list[MapLane] = []
    k = key.lane
    while True:
        k += direction
        if k == 0:
            k += direction
        other = road_map.lanes.get(LaneKey(key.road, key.section, k))
        if other is None:
            return found, None
        if other.type == "driving" and not other.bidirectional and other.forward == lane.forward:
            found.append(other)
            continue
        return found, other


def _run_ahead(s: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Per point: the arc length from it to the first point at or after it where `present` is False (m; RUN_FOREVER
    when it never is)."""
    ends = np.flatnonzero(~present)
    k = np.searchsorted(ends, np.arange(s.size))
    out = np.full(s.size, RUN_FOREVER)
    has = k < ends.size
    out[has] = s[ends[k[has]]] - s[has]
    return out


def _width_at(lane: MapLane, road_s: np.ndarray) -> np.ndarray:
    """Lane width at road coordinates (vectorised MapLane.width_at)."""
    if lane.s[0] <= lane.s[-1]:
        return np.interp(road_s, lane.s, lane.width)
    return np.interp(road_s, lane.s[::-1], lane.width[::-1])


def _heading_diff(a, b):
    return np.abs(np.arctan2(np.sin(a - b), np.cos(a - b)))


# ----------------------------------------------------------------------------- the route, precomputed


@dataclasses.dataclass
class _Change:
    """A lane change of the route from lane `from_key` to `to_key`.

    `a0`: first route index of the from-lane run that ends in the manoeuvre; `i0..i1`: the flagged
    manoeuvre; `b_end`: last index of the to-lane run. `off_from`/`off_to`: route-lateral offset of
    the two lanes' centrelines at every route index (held constant where a lane does not reach).
    """

    i0: int
    i1: int
    a0: int
    b_end: int
    from_key: LaneKey
    to_key: LaneKey
    off_from: np.ndarray
    off_to: np.ndarray
    width_to: np.ndarray


@dataclasses.dataclass
class _Crosswalk:
    """A crosswalk on the route: entry / exit (route s), outline polygon (N, 2), the route's points across it."""

    id: str
    s_in: float
    s_out: float
    polygon: np.ndarray
    path: np.ndarray


def _inside_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of the points (M, 2) lie inside the closed polygon (N, 2) (vectorised over both)."""
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    px, py = pts[:, 0:1], pts[:, 1:2]
    crosses = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(crosses & (px < xc), axis=1) % 2 == 1


def _distance_to_polyline(px: np.ndarray, py: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points to a polyline (K, 2) and the unit vector from each point to its nearest point."""
    a, b = line[:-1], line[1:]
    d = b - a
    l2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    t = np.clip(((px[:, None] - a[:, 0]) * d[:, 0] + (py[:, None] - a[:, 1]) * d[:, 1]) / l2, 0.0, 1.0)
    fx, fy = a[:, 0] + t * d[:, 0], a[:, 1] + t * d[:, 1]
    dist = np.hypot(fx - px[:, None], fy - py[:, None])
    k = np.argmin(dist, axis=1)
    rows = np.arange(px.size)
    best = dist[rows, k]
    ux = (fx[rows, k] - px) / np.maximum(best, 1e-9)
    uy = (fy[rows, k] - py) / np.maximum(best, 1e-9)
    return best, np.column_stack([ux, uy])


@dataclasses.dataclass
class _StopSign:
    """One stop sign on the route: its line (route s) and the route's path through the junction it guards."""

    id: str
    s_line: float
    conflict_xy: np.ndarray


class _RouteModel:
    """The route as arrays (s, x, y, heading, lanes, widths, limits) plus what the map says about each point.

    Everything here is computed once: per point the same-direction band (route-lateral coordinates),
    the opposite lane beside it, the lane changes and the stop signs along the route.
    """

    def __init__(self, road_map: RoadMap, route: Route) -> None:
        x, y = np.asarray(route.x, dtype=float), np.asarray(route.y, dtype=float)
        if x.size < 2 or x.size != y.size:
            raise ValueError(f"route must have >= 2 points with equal x/y lengths, got {x.size}/{y.size}")
        n0 = x.size

        def per_point(values, default, dtype=float):
            return np.asarray(values, dtype=dtype) if len(values) == n0 else np.full(n0, default, dtype=dtype)

        width = per_point(route.width, DEFAULT_LANE_WIDTH)
        limit = per_point(route.speed_limit, np.nan)
        change = per_point(route.lane_change, False, bool)
        names = list(route.lanes) if len(route.lanes) == n0 else [""] * n0
        keep = np.concatenate([[True], np.hypot(np.diff(x), np.diff(y)) > 1e-3])
        self.x, self.y = x[keep], y[keep]
        self.width = np.where(np.isfinite(width[keep]) & (width[keep] > 0), width[keep], DEFAULT_LANE_WIDTH)
        self.speed_limit = limit[keep]
        self.lane_change = change[keep]
        self.lane_names = [nm for nm, k in zip(names, keep, strict=True) if k]
        self.lane_keys = [LaneKey.parse(nm) if nm else None for nm in self.lane_names]
        self.n = n = self.x.size
        self.s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(self.x), np.diff(self.y)))])
        self.length = float(self.s[-1])
        self.heading = np.unwrap(np.arctan2(np.gradient(self.y), np.gradient(self.x)))
        self.nx, self.ny = -np.sin(self.heading), np.cos(self.heading)
        self.end_heading = math.atan2(self.y[-1] - self.y[-2], self.x[-1] - self.x[-2])
        self.map = road_map

        # Runs of equal lane name.
        self.runs: list[tuple[str, int, int]] = []
        start = 0
        for i in range(1, n + 1):
            if i == n or self.lane_names[i] != self.lane_names[start]:
                self.runs.append((self.lane_names[start], start, i - 1))
                start = i
        self.runs_by_lane: dict[str, list[tuple[int, int]]] = {}
        for name, a, b in self.runs:
            if name:
                self.runs_by_lane.setdefault(name, []).append((a, b))

        self._bands()
        self.changes = self._changes()
        self.stop_signs = self._stop_signs()
        self.crosswalks = self._crosswalks()

    # -- per-point lane band ---------------------------------------------------------------
    def _bands(self) -> None:
        n = self.n
        self.centre = np.zeros(n)  # route-lateral offset of the point's own lane centre
        self.own_width = self.width.copy()
        self.band_left = 0.5 * self.width
        self.band_right = -0.5 * self.width
        self.opposite = np.zeros(n)  # width of the oncoming lane left of a single-lane band (0: none)
        # route-lateral offset of the centre of the nearest same-direction lane to the left / right (nan: none)
        self.beside_left = np.full(n, np.nan)
        self.beside_right = np.full(n, np.nan)
        for name, a, b in self.runs:
            key = LaneKey.parse(name) if name else None
            lane = self.map.lanes.get(key) if key is not None else None
            if lane is None:
                continue
            sl = slice(a, b + 1)
            u, qx, qy, _ = _project_onto_lane(lane, self.x[sl], self.y[sl])
            idx = np.arange(len(lane.x))
            road_s = np.interp(u, idx, lane.s)
            c = (qx - self.x[sl]) * self.nx[sl] + (qy - self.y[sl]) * self.ny[sl]
            w = np.interp(u, idx, lane.width)
            left_dir = 1 if lane.forward else -1
            lefts, stop_left = _side_lanes(self.map, key, lane, left_dir)
            rights, _ = _side_lanes(self.map, key, lane, -left_dir)
            extra_left = sum((_width_at(o, road_s) for o in lefts), np.zeros(u.size))
            extra_right = sum((_width_at(o, road_s) for o in rights), np.zeros(u.size))
            self.centre[sl] = c
            self.own_width[sl] = w
            self.band_left[sl] = c + 0.5 * w + extra_left
            self.band_right[sl] = c - 0.5 * w - extra_right
            if lefts:
                self.beside_left[sl] = c + 0.5 * w + 0.5 * _width_at(lefts[0], road_s)
            if rights:
                self.beside_right[sl] = c - 0.5 * w - 0.5 * _width_at(rights[0], road_s)
            if (
                not lefts
                and not rights  # with a same-direction lane beside, passing needs no oncoming lane
                and stop_left is not None
                and stop_left.type == "driving"
                and not stop_left.bidirectional
                and stop_left.forward != lane.forward
                and not lane.in_junction
            ):
                self.opposite[sl] = _width_at(stop_left, road_s)
        # how far each point's lane beside runs on along the route (m; the side config's side_lane_min_run_m)
        self.side_run_left = _run_ahead(self.s, self.band_left - (self.centre + 0.5 * self.own_width) > SIDE_LANE_MIN_W)
        self.side_run_right = _run_ahead(
            self.s, (self.centre - 0.5 * self.own_width) - self.band_right > SIDE_LANE_MIN_W
        )

    # -- lane changes ----------------------------------------------------------------------
    def _changes(self) -> list[_Change]:
        flags = self.lane_change
        changes = []
        i = 0
        n = self.n
        while i < n:
            if not flags[i]:
                i += 1
                continue
            i0 = i
            while i + 1 < n and flags[i + 1]:
                i += 1
            i1 = i
            i += 1
            from_key = self.lane_keys[max(i0 - 1, 0)]
            to_key = self.lane_keys[min(i1 + 1, n - 1)]
            if from_key is None or to_key is None or from_key == to_key:
                continue
            from_lane, to_lane = self.map.lanes.get(from_key), self.map.lanes.get(to_key)
            if from_lane is None or to_lane is None:
                continue
            a0 = max(i0 - 1, 0)
            while a0 > 0 and self.lane_keys[a0 - 1] == from_key:
                a0 -= 1
            j = next((k for k in range(i0, n) if self.lane_keys[k] == to_key), i1)
            b_end = j
            while b_end + 1 < n and self.lane_keys[b_end + 1] == to_key:
                b_end += 1
            sl = slice(a0, b_end + 1)
            off = {}
            for name, lane in (("from", from_lane), ("to", to_lane)):
                u, qx, qy, valid = _project_onto_lane(lane, self.x[sl], self.y[sl])
                o = (qx - self.x[sl]) * self.nx[sl] + (qy - self.y[sl]) * self.ny[sl]
                off[name] = (_hold_invalid(o, valid), np.interp(u, np.arange(len(lane.x)), lane.width))
            off_from = np.zeros(n)
            off_from[sl] = off["from"][0]
            off_from[b_end + 1 :] = off["from"][0][-1]
            off_to = np.zeros(n)
            off_to[sl] = off["to"][0]
            off_to[:a0] = off["to"][0][0]
            width_to = np.full(n, float(np.median(off["to"][1])))
            width_to[sl] = off["to"][1]
            changes.append(_Change(i0, i1, a0, b_end, from_key, to_key, off_from, off_to, width_to))
        return changes

    # -- stop signs ------------------------------------------------------------------------
    def _stop_signs(self) -> list[_StopSign]:
        """Every (stop sign, pass of the route through a lane it controls), one per stop line."""
        signs: dict[float, _StopSign] = {}
        for sign in self.map.signals_of_kind("stop"):
            for key in sign.controlled_lanes:
                lane = self.map.lanes.get(key)
                for a, b in self.runs_by_lane.get(key.name, []):
                    junction = lane is None or lane.in_junction
                    if junction and a == 0:
                        continue  # the route starts inside the junction: the line is behind
                    line = a if junction else b
                    s_line = self.line_s(lane, junction, line)
                    if junction:
                        c0, c1 = a, b
                    else:  # the controlled lane is the approach: the junction is the next run
                        nxt = next(((ra, rb) for _, ra, rb in self.runs if ra == b + 1), (b, b))
                        c0, c1 = nxt
                    xy = np.column_stack([self.x[c0 : c1 + 1], self.y[c0 : c1 + 1]])
                    signs.setdefault(round(s_line * 2.0) / 2.0, _StopSign(f"{sign.id}@{line}", s_line, xy))
        return sorted(signs.values(), key=lambda st: st.s_line)

    # -- crosswalks ------------------------------------------------------------------------
    def _crosswalks(self) -> list[_Crosswalk]:
        """Every crosswalk the route crosses: its entry and exit (route s), outline and the route across it."""
        out = []
        pts = np.column_stack([self.x, self.y])
        for cw in getattr(self.map, "crosswalks", ()):
            poly = np.asarray(cw.polygon, dtype=float)
            if poly.shape[0] < 3:
                continue
            lo, hi = poly.min(axis=0) - 1.0, poly.max(axis=0) + 1.0
            near = np.flatnonzero(np.all((pts >= lo) & (pts <= hi), axis=1))
            if near.size == 0:
                continue
            inside = near[_inside_polygon(pts[near], poly)]
            if inside.size == 0:
                continue
            # one crossing per run of consecutive route points inside (a route may cross twice)
            for run in np.split(inside, np.flatnonzero(np.diff(inside) > 1) + 1):
                a, b = int(run[0]), int(run[-1])
                s_in = float(self.s[max(a - 1, 0)] + 0.5 * (self.s[a] - self.s[max(a - 1, 0)]))
                s_out = float(self.s[b] + 0.5 * (self.s[min(b + 1, self.n - 1)] - self.s[b]))
                path = pts[max(a - 1, 0) : min(b + 2, self.n)]
                out.append(_Crosswalk(cw.id, s_in, s_out, poly, path))
        return sorted(out, key=lambda c: c.s_in)

    # -- lookups ---------------------------------------------------------------------------
    def line_s(self, lane: MapLane | None, junction: bool, i: int) -> float:
        """Route s of a lane's stop line: the entry of a junction lane, the end of an approach lane.

        `i` is the route index where the route enters (junction) or leaves (approach) that lane; the
        lane's own end point, projected near it, places the line between route points.
        """
        if lane is not None:
            k = 0 if junction else -1
            s, dist = self.project(
                float(lane.x[k]), float(lane.y[k]), self.index_at(self.s[i] - 5.0), self.index_at(self.s[i] + 5.0) + 2
            )
            if dist < 2.0:
                return s
        return float(self.s[i])

    def index_at(self, s: float) -> int:
        """Route point index at or before arc length s."""
        return int(np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.n - 1))

    def project(self, x: float, y: float, lo: int = 0, hi: int | None = None, yaw: float | None = None):
        """(s, distance) of the nearest point of route segments lo..hi (heading-aware when yaw is given)."""
        hi = self.n - 1 if hi is None else min(hi, self.n - 1)
        lo = max(0, min(lo, hi - 1))
        ax, ay = self.x[lo:hi], self.y[lo:hi]
        dx, dy = self.x[lo + 1 : hi + 1] - ax, self.y[lo + 1 : hi + 1] - ay
        l2 = np.maximum(dx * dx + dy * dy, 1e-12)
        t = np.clip(((x - ax) * dx + (y - ay) * dy) / l2, 0.0, 1.0)
        d = np.hypot(x - (ax + t * dx), y - (ay + t * dy))
        if yaw is not None:
            d = np.where(_heading_diff(np.arctan2(dy, dx), yaw) <= math.pi / 2, d, np.inf)
        k = int(np.argmin(d))
        return float(self.s[lo + k] + t[k] * math.sqrt(l2[k])), float(d[k])

    def point(self, s: np.ndarray, off: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map x, y of route arc lengths s shifted by the offsets `off` (per route point); straight beyond the ends."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        sc = np.clip(s, 0.0, self.length)
        h = np.interp(sc, self.s, self.heading)
        o = np.interp(sc, self.s, off)
        x = np.interp(sc, self.s, self.x) - np.sin(h) * o
        y = np.interp(sc, self.s, self.y) + np.cos(h) * o
        beyond = s - sc
        if np.any(beyond != 0.0):
            hb = np.where(s > self.length, self.end_heading, h)
            x = x + beyond * np.cos(hb)
            y = y + beyond * np.sin(hb)
        return x, y

    def lateral(self, x: float, y: float, s: float) -> float:
        """Signed offset (left > 0) of (x, y) from the route point at arc length s."""
        sc = min(max(s, 0.0), self.length)
        h = float(np.interp(sc, self.s, self.heading))
        px, py = float(np.interp(sc, self.s, self.x)), float(np.interp(sc, self.s, self.y))
        return -math.sin(h) * (x - px) + math.cos(h) * (y - py)


@dataclasses.dataclass(frozen=True)
class _Pass:
    """An open pass round standing obstacles: the opposite lane is drivable up to route s `reach`; the
    reference shifts `shift` m left (route-lateral) beside the blockers, which span s_rear..s_front."""

    blocker: str
    reach: float
    s_rear: float
    s_front: float
    shift: float
    ramp: float

    def merged(self, other: _Pass) -> _Pass:
        """Both passes as one (the later blocker's id; the union of the extents; the larger shift)."""
        blocker = other.blocker if other.reach >= self.reach else self.blocker
        return _Pass(
            blocker,
            max(self.reach, other.reach),
            min(self.s_rear, other.s_rear),
            max(self.s_front, other.s_front),
            max(self.shift, other.shift),
            max(self.ramp, other.ramp),
        )


@dataclasses.dataclass
class _SignState:
    """State of one stop sign: approach -> waiting (since `since`) -> released."""

    state: str = "approach"
    since: float | None = None


# ----------------------------------------------------------------------------- the core


class PipelineCore:
    """Turns one GroundTruth frame (plus optional light states and predictions) into a PlanRequest.

    Holds the per-route state that must persist across ticks: the ego's monotone progress along the
    route, which lane changes are done, the stop-sign state machines and the previous trajectory.
    `explain` describes the last step's decisions (for logs and notes).
    """

    def __init__(self, road_map: RoadMap, route: Route, config: CoreConfig | None = None) -> None:
        self.config = config or CoreConfig()
        self.road_map = road_map
        self.route = route
        self.session = route.session
        self.model = _RouteModel(road_map, route)
        self._s_ego: float | None = None
        self._latched = 0
        self._off_cache: tuple[int, np.ndarray] | None = None
        self._previous: Trajectory | None = None
        self._last_stamp: float | None = None
        self._signs = {sign.id: _SignState() for sign in self.model.stop_signs}
        self._standing: dict[str, tuple[float, float, float]] = {}  # actor id -> (x, y, since) where it stopped
        self._crosswalk_blocked: dict[str, float] = {}  # crosswalk id -> last stamp a pedestrian blocked it
        self._queued: dict[str, float] = {}  # actor id -> when it last stood queued before a stop (this standstill)
        self._pass: _Pass | None = None  # the open pass round a standing obstacle
        self._now = 0.0
        self.explain: dict = {}

    # -- bookkeeping -------------------------------------------------------------------------
    def observe_reply(self, reply: PlanReply | None) -> None:
        """Remember the planner's trajectory for stitching the next request; None forgets it."""
        ok = reply is not None and reply.status in ("ok", "fallback") and reply.trajectory is not None
        self._previous = reply.trajectory if ok and reply.trajectory.stamp is not None else None

    @property
    def lane_changes_done(self) -> int:
        """How many of the route's lane changes the ego has completed."""
        return self._latched

    def stop_sign_states(self) -> dict[str, str]:
        """State of every stop sign on the route: approach, waiting or released."""
        return {k: v.state for k, v in self._signs.items()}

    # -- the step ----------------------------------------------------------------------------
    def step(
        self,
        gt: GroundTruth,
        light_states: Mapping[str, str] | None = None,
        predictions: Mapping[str | int, Sequence[Prediction]] | None = None,
        *,
        predictions_stamp: float | None = None,
        now: float | None = None,
        fetch_predictions: Callable[[], tuple[Mapping[str | int, Sequence[Prediction]], float] | None] | None = None,
    ) -> PlanRequest | SafeStop:
        """The plan request for `gt`, or a SafeStop marker (stale inputs, ego off the route).

        `light_states` overrides GroundTruth.traffic_lights' states by light id (e.g. from perception);
        `predictions` maps actor ids to hypotheses valid from `predictions_stamp` (default gt.stamp);
        `now` is the sim clock's time, against which the ground truth's age is judged.
        `fetch_predictions` (instead of `predictions`) is called for (predictions, stamp) or None only once the
        request needs them, after the reference path and the stops: a bus agent waiting for the prediction
        service does that work meanwhile.
        """
        cfg, m = self.config, self.model
        ego = gt.ego
        age = 0.0 if now is None else now - gt.stamp
        if age > cfg.max_input_age_s:
            return StaleInputs(
                "stale_inputs",
                f"ground truth is {age:.3f} s old (max {cfg.max_input_age_s:g} s)",
                gt.tick,
                gt.stamp,
                ego,
            )
        if self._last_stamp is not None and gt.stamp < self._last_stamp - 1e-9:
            return StaleInputs(
                "stale_inputs",
                f"ground truth at {gt.stamp:.3f} s is older than {self._last_stamp:.3f} s",
                gt.tick,
                gt.stamp,
                ego,
            )
        located = self._locate(ego)
        if located is None:
            return OffRoute(
                "off_route", f"ego is more than {cfg.max_route_offset_m:g} m from the route", gt.tick, gt.stamp, ego
            )
        self._last_stamp = gt.stamp
        s_e = located
        d_e = float(m.lateral(ego.x, ego.y, s_e))
        self._update_lane_changes(s_e, d_e)
        off = self._offsets()

        v = max(float(ego.v), 0.0)
        ahead = max(cfg.path_min_ahead_m, v * cfg.horizon_s * cfg.path_time_factor + cfg.path_margin_m)
        s_to = s_e + ahead
        s_front = s_e + 0.5 * ego.length
        target = self._target_lane(s_e)
        trim = self._trimmed_sides(s_e, d_e, off, target)
        ps, px, py, left, right = self._reference(s_e - cfg.path_behind_m, s_to, off, trim=trim)

        self._update_standing(gt)
        stops = self._stops(gt, light_states, s_e, s_front, s_to, off)
        passing = self._passing(gt.actors, ps, px, py, s_front, [s for _, s in stops], off, float(ego.width), v)
        if passing is not None:
            # the reference swings round the blocker; the opposite lane is drivable up to the pass's end
            ps, px, py, left, right = self._reference(
                s_e - cfg.path_behind_m, s_to, off + self._nudge(), pass_reach=self._pass.reach, trim=trim
            )
        limit = float(np.interp(s_e, m.s, m.speed_limit)) if m.speed_limit.size else math.nan
        desired = min(limit, cfg.speed_cap) if math.isfinite(limit) and limit > 0 else cfg.speed_cap
        if fetch_predictions is not None:
            found = fetch_predictions()
            predictions, predictions_stamp = found if found is not None else (None, None)
        reach = max(float(np.max(np.abs(left))), float(np.max(np.abs(right))))
        obstacles, predicted = self._obstacles(gt, predictions, predictions_stamp, (px, py, reach))
        previous = self._previous
        if previous is not None and not (previous.stamp <= gt.stamp <= previous.stamp + previous.t[-1]):
            previous = None
        self.explain = {
            "route_s": s_e,
            "route_lateral": d_e,
            "path": (float(ps[0]), float(ps[-1])),
            "stops": [(st.kind, round(s, 2)) for st, s in stops],
            "target_lane": None if target is None else (target.d, target.width),
            "passing": passing,
            "desired_speed": desired,
            "predicted": predicted,
            "stop_signs": self.stop_sign_states(),
        }
        return PlanRequest(
            request_id=f"{gt.session or self.session}-{gt.tick}",
            stamp=gt.stamp,
            ego=EgoState(
                x=float(ego.x),
                y=float(ego.y),
                yaw=float(ego.yaw),
                v=v,
                a=float(ego.a),
                kappa=float(ego.kappa),
                length=float(ego.length),
                width=float(ego.width),
            ),
            reference_path=Polyline(x=px.tolist(), y=py.tolist()),
            road=RoadBounds(left=left.tolist(), right=right.tolist()),
            desired_speed=desired,
            obstacles=obstacles,
            stops=[st for st, _ in stops],
            style=cfg.style,
            previous_trajectory=previous,
            target_lane=target,
            options=PlanOptions(
                horizon=cfg.horizon_s, deadline_ms=cfg.deadline_ms, lateral_offsets=self._lateral_offsets(s_e, off)
            ),
        )

    def _lateral_offsets(self, s_e: float, off: np.ndarray) -> list[float]:
        """The planner's terminal offsets (m from the reference path): the schema's default grid, its outermost
        values moved onto the centres of the same-direction lanes beside the ego's where there are such (a
        lane width apart, 3-4 m, not the grid's 3 m: a pass or a lane change ends centred in that lane, not
        half a metre towards the car it passes, nor short of a whole-lane shift from standstill)."""
        m = self.model
        grid = list(PlanOptions().lateral_offsets)
        at = min(max(s_e, 0.0), m.length)
        o = float(np.interp(at, m.s, off))
        for side, centres in ((1, m.beside_left), (-1, m.beside_right)):
            c = float(np.interp(at, m.s, centres))  # nan where no lane is beside (nan spreads)
            if math.isfinite(c) and 2.0 <= side * (c - o) <= 6.0:
                outer = max(grid) if side > 0 else min(grid)
                grid[grid.index(outer)] = round(c - o, 2)
        return sorted(grid)

    # -- ego on the route --------------------------------------------------------------------
    def _locate(self, ego: EgoTruth) -> float | None:
        """The ego's arc length on the route: searched near the last one and kept monotone; None when off the route."""
        m, cfg = self.model, self.config
        if self._s_ego is not None:
            lo = m.index_at(self._s_ego - 5.0)
            hi = m.index_at(self._s_ego + 30.0 + 3.0 * max(ego.v, 0.0)) + 2
            s, dist = m.project(ego.x, ego.y, lo, hi)
            if dist <= cfg.relocalize_m:
                self._s_ego = max(s, self._s_ego)
                return self._s_ego
        s, dist = m.project(ego.x, ego.y, yaw=ego.yaw)
        if not math.isfinite(dist) or dist > cfg.max_route_offset_m:
            return None
        self._s_ego = s
        return s

    # -- lane changes ------------------------------------------------------------------------
    def _update_lane_changes(self, s_e: float, d_e: float) -> None:
        """Mark a lane change done once the ego's centre is nearer the target lane's centreline."""
        m, deadline = self.model, self.config.lane_change_deadline_m
        i = m.index_at(s_e)
        while self._latched < len(m.changes):
            c = m.changes[self._latched]
            if i < c.a0:
                return
            off_from = float(np.interp(s_e, m.s, c.off_from))
            off_to = float(np.interp(s_e, m.s, c.off_to))
            overdue = deadline is not None and s_e >= m.s[c.i0] + deadline
            if abs(d_e - off_to) >= abs(d_e - off_from) and not overdue:
                return
            self._latched += 1

    def _offsets(self) -> np.ndarray:
        """Route-lateral offset of the reference (the ego's lane centre) at every route point."""
        if self._off_cache is not None and self._off_cache[0] == self._latched:
            return self._off_cache[1]
        m = self.model
        off = np.zeros(m.n)
        done = m.changes[: self._latched]
        if done:
            last = done[-1]
            off[:] = last.off_to
        if self._latched < len(m.changes):
            c = m.changes[self._latched]
            off[c.a0 :] = c.off_from[c.a0 :]
        self._off_cache = (self._latched, off)
        return off

    def _target_lane(self, s_e: float) -> TargetLane | None:
        """The lane the route changes into, while the ego is on the run that leads into the change."""
        m = self.model
        if self._latched >= len(m.changes):
            return None
        c = m.changes[self._latched]
        i = m.index_at(s_e)
        if not c.a0 <= i <= c.b_end:
            return None
        d = float(np.interp(s_e, m.s, c.off_to) - np.interp(s_e, m.s, c.off_from))
        if abs(d) < 0.5:
            return None
        width = float(np.interp(s_e, m.s, c.width_to))
        return TargetLane(d=d, width=min(max(width, 0.5), 10.0))

    # -- reference path and bounds ------------------------------------------------------------
    def _trimmed_sides(self, s_e: float, d_e: float, off: np.ndarray, target: TargetLane | None) -> tuple[bool, bool]:
        """(left, right): whether the lane beside on that side is held to `side_lane_min_run_m` (see _reference):
        not the side the route changes to, nor the side the ego is in (it must be able to drive out of it)."""
        m = self.model
        if self.config.side_lane_min_run_m <= 0:
            return False, False
        o = float(np.interp(s_e, m.s, off))
        c = float(np.interp(s_e, m.s, m.centre)) - o  # the ego's lane centre from the reference
        half = 0.5 * float(np.interp(s_e, m.s, m.own_width))
        rel = d_e - o
        in_left, in_right = rel > c + half, rel < c - half
        to_left = target is not None and target.d > 0
        to_right = target is not None and target.d < 0
        return not (in_left or to_left), not (in_right or to_right)

    def _reference(
        self,
        s_from: float,
        s_to: float,
        off: np.ndarray,
        pass_reach: float | None = None,
        trim: tuple[bool, bool] = (False, False),
    ):
        """Route arc lengths, x, y and road bounds of the reference points between s_from and s_to.

        With `pass_reach`, the oncoming lane beside a single-lane band is added to the left bound up to there.
        A side in `trim` (left, right) keeps its lane beside only where that lane runs on `side_lane_min_run_m`
        or more along the route: a pass into a lane that ends (a turn lane, long_route_mixed seeds 1 and 3: past
        a queue at a red light into the turn lane beside it) left the ego standing a lane's width off the route
        with no room to shift back."""
        m, sp = self.model, self.config.path_spacing_m
        L = m.length
        k0 = math.ceil(max(s_from, 0.0) / sp - 1e-9)
        k1 = math.floor(min(s_to, L) / sp + 1e-9)
        g = sp * np.arange(k0, k1 + 1, dtype=float)
        if s_to >= L or g.size == 0:
            g = np.append(g[g < L - 0.3 * sp], L)
        if s_to > g[-1] + 1e-9 and g[-1] >= L:
            g = np.append(g, L + sp * np.arange(1, math.ceil((s_to - L) / sp) + 1))
        if g.size < 2:
            g = np.append(g, g[-1] + sp)
        x, y = m.point(g, off)
        sc = np.clip(g, 0.0, L)
        o = np.interp(sc, m.s, off)
        left = np.interp(sc, m.s, m.band_left) - o
        right = np.interp(sc, m.s, m.band_right) - o
        run_min = self.config.side_lane_min_run_m
        if trim[0]:
            own = np.interp(sc, m.s, m.centre + 0.5 * m.own_width) - o
            left = np.where(np.interp(sc, m.s, m.side_run_left) < run_min, np.minimum(left, own), left)
        if trim[1]:
            own = np.interp(sc, m.s, m.centre - 0.5 * m.own_width) - o
            right = np.where(np.interp(sc, m.s, m.side_run_right) < run_min, np.maximum(right, own), right)
        if pass_reach is not None:
            left = left + np.where(g <= pass_reach, np.interp(sc, m.s, m.opposite), 0.0)
        keep = np.concatenate([[True], np.hypot(np.diff(x), np.diff(y)) > 0.05])
        g, x, y, left, right = g[keep], x[keep], y[keep], left[keep], right[keep]
        return g, x, y, np.maximum(left, MIN_BOUND), np.minimum(right, -MIN_BOUND)

    def _update_standing(self, gt: GroundTruth) -> None:
        """Where and since when (sim time) each actor has been standing; moving actors are forgotten.

        Standing means going nowhere: slower than `standing_speed` and within `standing_radius_m` of where
        it stopped (a move farther restarts the clock there). Judged on displacement, not on one frame's
        speed, because a perceived car's filtered speed jitters around zero (up to ~0.8 m/s while a new
        track's box settles) and an instantaneous threshold restarted its clock again and again."""
        cfg = self.config
        standing = {}
        for a in gt.actors:
            if a.kind != "static" and abs(a.v) >= cfg.standing_speed:
                continue
            at = self._standing.get(a.id)
            if at is None or math.hypot(a.x - at[0], a.y - at[1]) > cfg.standing_radius_m:
                at = (a.x, a.y, gt.stamp)
            standing[a.id] = at
        self._standing = standing
        self._queued = {k: t for k, t in self._queued.items() if k in standing}  # a move ends the queueing
        self._now = gt.stamp

    def standing_for(self, actor_id: str) -> float:
        """How long (s) the actor has been standing at the last step (0 when moving or unknown)."""
        at = self._standing.get(actor_id)
        return 0.0 if at is None else self._now - at[2]

    def _blocks_as_parked(self, a: Actor, s_a: float, stop_s: Sequence[float]) -> bool:
        """A vehicle counts as a standing obstacle once it stood `parked_after_s` with no stop ahead of it
        within `queue_gap_m` (a car waiting at a light or a sign is a queue, never passed). The clock runs
        from the last time it was queued: a car that waited at a red light and has not moved off yet when
        the light turns green is still the queue's head, not a parked car."""
        cfg = self.config
        if a.kind != "vehicle" or a.id not in self._standing:
            return False
        if any(0.0 <= s - s_a <= cfg.queue_gap_m for s in stop_s):
            self._queued[a.id] = self._now
            return False
        since = max(self._standing[a.id][2], self._queued.get(a.id, -math.inf))
        return self._now - since >= cfg.parked_after_s

    def _passing(
        self,
        actors: Sequence[Actor],
        ps,
        px,
        py,
        s_front: float,
        stop_s: Sequence[float] = (),
        off: np.ndarray | None = None,
        ego_width: float = 1.8,
        ego_speed: float = 0.0,
    ) -> str | None:
        """The standing obstacle blocking the lane ahead that the ego passes on the opposite lane (or None).

        Sets `self._pass`: the blockers' extent along the route and the reference's shift beside them, enough
        for the ego to pass `pass_clearance_m` from their left sides (within the opposite lane), kept until the
        ego's front is past the pass's end even once the blocker is out of sight."""
        cfg, m = self.config, self.model
        off = np.zeros(m.n) if off is None else off
        candidates = [a for a in actors if a.id in self._standing and (a.kind in cfg.pass_kinds or a.kind == "vehicle")]
        ax, ay = px[:-1], py[:-1]
        dx, dy = np.diff(px), np.diff(py)
        l2 = np.maximum(dx * dx + dy * dy, 1e-12)
        found: _Pass | None = None
        for a in candidates:
            if math.hypot(a.x - px[0], a.y - py[0]) > cfg.pass_lookahead_m + 60.0:
                continue
            t = np.clip(((a.x - ax) * dx + (a.y - ay) * dy) / l2, 0.0, 1.0)
            dist = np.hypot(a.x - (ax + t * dx), a.y - (ay + t * dy))
            k = int(np.argmin(dist))
            s_a = float(ps[k] + t[k] * (ps[k + 1] - ps[k]))
            if not 0.0 < s_a - s_front <= cfg.pass_lookahead_m:
                continue
            if a.kind not in cfg.pass_kinds and not self._blocks_as_parked(a, s_a, stop_s):
                continue
            seg_h = math.atan2(dy[k], dx[k])
            d_a = -math.sin(seg_h) * (a.x - px[k]) + math.cos(seg_h) * (a.y - py[k])  # from the reference
            rel = a.yaw - seg_h
            half = 0.5 * (abs(a.width * math.cos(rel)) + abs(a.length * math.sin(rel)))
            half_len = 0.5 * (abs(a.length * math.cos(rel)) + abs(a.width * math.sin(rel)))
            sc = min(max(s_a, 0.0), m.length)
            w = float(np.interp(sc, m.s, m.own_width))
            if abs(d_a) - half >= 0.5 * w:
                continue
            if d_a >= 0.5 * w:
                # its centre is past the lane's left edge (the oncoming lane, or the lane beside): the box only
                # reaches in, e.g. a car waiting on the oncoming lane whose perceived heading flips across (a
                # standing car's heading is unobservable). Passing it would drive into its lane and face it.
                continue
            # shift of the reference beside it: its left side + clearance + half the ego, inside the opposite lane
            o_a = float(np.interp(sc, m.s, off))
            room = float(np.interp(sc, m.s, m.band_left) + np.interp(sc, m.s, m.opposite)) - o_a - 0.5 * ego_width
            shift = min(max(d_a + half + cfg.pass_clearance_m + 0.5 * ego_width, 0.0), max(room - 0.2, 0.0))
            ramp = max(cfg.pass_ramp_m, cfg.pass_ramp_s * ego_speed)
            p = _Pass(a.id, s_a + half_len + cfg.pass_return_m, s_a - half_len, s_a + half_len, shift, ramp)
            found = p if found is None else found.merged(p)
        if found is None and self._pass is not None and s_front < self._pass.reach:
            found = self._pass  # keep a pass open until the ego is past it, even once the blocker is out of sight
        if found is None:
            self._pass = None
            return None
        old = self._pass
        fresh = old is None or found is old or s_front >= old.reach or found.s_rear > old.reach
        # the ramps keep the length they had when the pass opened (the reference stays put tick after tick)
        self._pass = found if fresh else dataclasses.replace(old.merged(found), ramp=old.ramp)
        opp = np.interp(np.clip(ps, 0.0, m.length), m.s, m.opposite)
        if not ((ps <= self._pass.reach) & (opp > 0.0)).any():
            return None
        return self._pass.blocker

    def _nudge(self) -> np.ndarray:
        """Route-lateral shift of the reference at every route point for the open pass (smooth ramps in and out).

        The shift ramps up over the pass's ramp length to reach its full value `pass_clearance_m` before the blocker's
        rear, holds beside it and ramps back down after its front (a quintic smoothstep: continuous in slope
        and curvature, so the reference stays smooth)."""
        p, m, cfg = self._pass, self.model, self.config
        if p is None or p.shift <= 0.0:
            return np.zeros(m.n)
        ramp = p.ramp
        gap = 0.5 * cfg.pass_clearance_m + 1.0
        ramp_out = max(min(ramp, p.reach - p.s_front - gap), 1.0)
        u_in = np.clip((m.s - (p.s_rear - gap - ramp)) / ramp, 0.0, 1.0)
        u_out = np.clip(((p.s_front + gap + ramp_out) - m.s) / ramp_out, 0.0, 1.0)
        u = np.minimum(u_in, u_out)
        return p.shift * u**3 * (10.0 - 15.0 * u + 6.0 * u * u)

    # -- stops -------------------------------------------------------------------------------
    def _stops(self, gt: GroundTruth, light_states, s_e: float, s_front: float, s_to: float, off: np.ndarray):
        """(StopPoint, route s) of the active lights, stop signs and goal ahead, nearest first."""
        m = self.model
        found: list[tuple[float, str]] = []
        lo, hi = m.index_at(s_e), m.index_at(s_to)

        def ahead(s: float) -> bool:
            return s_front - STOP_BEHIND_TOLERANCE <= s <= s_to

        for light in gt.traffic_lights:
            state = (light_states or {}).get(light.id, light.state)
            kind = LIGHT_STOPS.get(state)
            if kind is None:
                continue
            s_line = self._light_line(light, lo, hi)
            if s_line is not None and ahead(s_line):
                found.append((s_line, kind))
        for s_line in self._stop_sign_lines(gt, s_e, s_front, s_to):
            found.append((s_line, "stop_sign"))
        for s_line in self._crosswalk_lines(gt, s_front, s_to):
            # `crosswalk`: held when the planner can stop comfortably, dropped otherwise (a pedestrian's right of way
            # never calls for an emergency stop on the crosswalk; the planner's collision checks still guard the walker)
            found.append((s_line, "crosswalk"))
        # The goal holds the front bumper just past the route's end, so the ego's centre reaches it
        # (the Leaderboard completes a route at > 99 % within 10 m of its end).
        s_goal = m.length + 0.5 * gt.ego.length + GOAL_OVERSHOOT_M
        if s_goal <= s_to and ahead(s_goal):
            found.append((s_goal, "goal"))
        unique = sorted(set((round(s, 3), k) for s, k in found))
        if not unique:
            return []
        xs, ys = m.point(np.array([s for s, _ in unique]), off)
        return [(StopPoint(x=float(x), y=float(y), kind=k), s) for (s, k), x, y in zip(unique, xs, ys, strict=True)]

    def _light_line(self, light: TrafficLight, lo: int, hi: int) -> float | None:
        """Route s of the stop line of a light controlling a lane of the route between indices lo and hi."""
        m = self.model
        best = None
        for j, name in enumerate(light.lanes):
            for a, b in m.runs_by_lane.get(name, []):
                if a > hi or b < lo:
                    continue
                key = LaneKey.parse(name)
                lane = self.road_map.lanes.get(key) if key else None
                junction = lane is None or lane.in_junction
                if junction and a == 0:
                    continue  # the route starts inside the controlled lane: the line is behind
                i = a if junction else b
                s_line = m.line_s(lane, junction, i)
                if light.stop_x and len(light.stop_x) == len(light.stop_y):
                    if len(light.stop_x) == len(light.lanes):
                        sx, sy = light.stop_x[j], light.stop_y[j]
                    else:
                        k = int(
                            np.argmin(np.hypot(np.subtract(light.stop_x, m.x[i]), np.subtract(light.stop_y, m.y[i])))
                        )
                        sx, sy = light.stop_x[k], light.stop_y[k]
                    s_p, dist = m.project(sx, sy, m.index_at(s_line - 15.0), m.index_at(s_line + 15.0) + 2)
                    if dist <= 4.0:
                        s_line = s_p
                best = s_line if best is None else min(best, s_line)
        return best

    def _stop_sign_lines(self, gt: GroundTruth, s_e: float, s_front: float, s_to: float) -> list[float]:
        """Advance every stop sign's state machine; the stop lines that still hold the ego."""
        cfg = self.config
        ego = gt.ego
        lines = []
        for sign in self.model.stop_signs:
            st = self._signs[sign.id]
            if st.state == "released":
                continue
            gap = sign.s_line - s_front
            if gap < -STOP_BEHIND_TOLERANCE - 1.0:
                st.state = "released"  # passed (e.g. the route started at the line)
                continue
            if sign.s_line > s_to:
                continue
            if st.state == "approach" and abs(ego.v) < cfg.stop_speed and gap <= cfg.stop_sign_near_m:
                st.state, st.since = "waiting", gt.stamp
            if st.state == "waiting":
                waited = gt.stamp - (st.since or gt.stamp)
                give_up = cfg.stop_sign_give_up_s > 0 and waited >= cfg.stop_sign_give_up_s
                if waited >= cfg.stop_sign_wait_s and (give_up or self._junction_clear(gt, sign)):
                    st.state = "released"
                    continue
            lines.append(sign.s_line)
        return lines

    def _crosswalk_lines(self, gt: GroundTruth, s_front: float, s_to: float) -> list[float]:
        """Hold lines (route s, 0.5 m before the entry) of the crosswalks ahead that a pedestrian is on.

        A pedestrian inside the crosswalk's bounding box (grown by 1 m: stepping on) blocks it when it is
        within half the ego's width plus `crosswalk_corridor_m` of the route across it (unless walking off it,
        already clear of the ego's half width), or walking towards that route and due there within
        `crosswalk_clear_s` (about the time to cross from the line: 0.5 m + its width + the ego's length). The
        hold lasts `crosswalk_release_s` after the last blocking frame. Entering then would leave the ego
        stopped on the crosswalk with walkers heading into its side (junction_pedestrians on perception: the
        ego crept in between walkers, found no feasible plan and was walked into)."""
        cfg = self.config
        if not self.model.crosswalks:
            return []
        peds = [a for a in gt.actors if a.kind == "pedestrian"]
        px = np.array([a.x for a in peds])
        py = np.array([a.y for a in peds])
        vx = np.array([a.v * math.cos(a.yaw) for a in peds])
        vy = np.array([a.v * math.sin(a.yaw) for a in peds])
        corridor = 0.5 * gt.ego.width + cfg.crosswalk_corridor_m
        lines = []
        for cw in self.model.crosswalks if peds else ():
            s_line = cw.s_in - 0.5
            if s_line < s_front - STOP_BEHIND_TOLERANCE or s_line > s_to:
                continue
            lo, hi = cw.polygon.min(axis=0) - 1.0, cw.polygon.max(axis=0) + 1.0
            box = (px >= lo[0]) & (px <= hi[0]) & (py >= lo[1]) & (py <= hi[1])
            if not box.any():
                continue
            idx = np.flatnonzero(box)
            dist, u = _distance_to_polyline(px[idx], py[idx], cw.path)
            closing = vx[idx] * u[:, 0] + vy[idx] * u[:, 1]  # speed towards the route, m/s
            due = (closing > 0.1) & (dist - corridor <= closing * cfg.crosswalk_clear_s)
            # on the path: unless already walking off it (past the ego's half width, leaving at > 0.5 m/s)
            on = (dist <= corridor) & ((closing > -0.5) | (dist <= 0.5 * gt.ego.width + 0.3))
            if np.any(on | due):
                self._crosswalk_blocked[cw.id] = gt.stamp
        for cw in self.model.crosswalks:
            s_line = cw.s_in - 0.5
            if s_line < s_front - STOP_BEHIND_TOLERANCE or s_line > s_to:
                continue
            if gt.stamp - self._crosswalk_blocked.get(cw.id, -math.inf) <= cfg.crosswalk_release_s:
                lines.append(s_line)
        return lines

    def _junction_clear(self, gt: GroundTruth, sign: _StopSign) -> bool:
        """No moving road user within conflict_radius_m of the route's junction path, none standing on it."""
        cfg, ego = self.config, gt.ego
        if sign.conflict_xy.size == 0:
            return True
        ch, sh = math.cos(ego.yaw), math.sin(ego.yaw)
        for a in gt.actors:
            if a.kind == "static":
                continue
            rx, ry = a.x - ego.x, a.y - ego.y
            if rx * ch + ry * sh < 0.0 and math.hypot(rx, ry) < 15.0 and math.cos(a.yaw - ego.yaw) > 0.7:
                continue  # queued behind the ego on its own approach
            dist = float(np.min(np.hypot(sign.conflict_xy[:, 0] - a.x, sign.conflict_xy[:, 1] - a.y)))
            if dist < cfg.conflict_radius_m and (abs(a.v) > 0.5 or dist < 2.5):
                return False
        return True

    # -- obstacles ---------------------------------------------------------------------------
    def _obstacles(self, gt: GroundTruth, predictions, predictions_stamp, corridor=None):
        """Actors near the ego that can meet its candidates, as Obstacles (nearest first); hypotheses from a
        fresh prediction set. `corridor` = (path x, path y, the road bounds' largest |offset|, m)."""
        cfg, ego = self.config, gt.ego
        fresh = None
        if predictions is not None:
            stamp = gt.stamp if predictions_stamp is None else predictions_stamp
            age = gt.stamp - stamp
            if age <= cfg.max_prediction_age_s:
                fresh = ({str(k): v for k, v in predictions.items()}, max(age, 0.0))
        near = []
        for a in gt.actors:
            dist = math.hypot(a.x - ego.x, a.y - ego.y)
            if dist <= cfg.obstacle_radius_m:
                near.append((dist, a))
        if corridor is not None and near:
            keep = self._can_meet([a for _, a in near], fresh[0] if fresh else {}, ego, *corridor)
            near = [item for item, k in zip(near, keep, strict=True) if k]
        near.sort(key=lambda item: item[0])
        out, predicted = [], 0
        for _, a in near[:MAX_OBSTACLES]:
            yaw, v, acc = a.yaw, a.v, a.a
            if a.kind == "static":
                v, acc = 0.0, 0.0
            elif v < 0.0:
                yaw, v, acc = yaw + math.pi, -v, -acc
            hyps = []
            if fresh is not None and a.id in fresh[0]:
                hyps = _retime(fresh[0][a.id], fresh[1])
                predicted += bool(hyps)
            out.append(
                Obstacle(
                    id=a.id,
                    kind=a.kind,
                    x=a.x,
                    y=a.y,
                    yaw=math.atan2(math.sin(yaw), math.cos(yaw)),
                    v=v,
                    a=acc,
                    length=a.length,
                    width=a.width,
                    predictions=hyps,
                )
            )
        return out, predicted if fresh is not None else None

    def _can_meet(self, actors: list[Actor], hypotheses: Mapping, ego: EgoTruth, px, py, bound: float) -> np.ndarray:
        """Which actors can come near enough to the ego's candidates to matter over the horizon (bool per actor).

        Every candidate keeps the ego's edges within the road bounds, so it stays within `bound` + half the
        ego's diagonal of the reference path (or as far as the ego already is, if farther). An actor whose
        box, moved as far as it can go over the horizon, stays `obstacle_clearance_m` clear of that band
        cannot collide with any candidate nor be a lead or a merge gap: it is left out of the request (in a
        junction full of pedestrians, three quarters of the actors within `obstacle_radius_m`). How far it
        can go: the farthest sample of its hypotheses from where it is (with their last speed to the end
        of the horizon), or |v| * horizon at constant velocity, as the planner would move it.
        """
        cfg = self.config
        line = np.column_stack([np.asarray(px, dtype=float), np.asarray(py, dtype=float)])
        ax = np.array([a.x for a in actors] + [ego.x])
        ay = np.array([a.y for a in actors] + [ego.y])
        dist, _ = _distance_to_polyline(ax, ay, line)
        half_ego = 0.5 * math.hypot(ego.length, ego.width)
        band = max(bound, float(dist[-1])) + half_ego
        size = np.array([0.5 * math.hypot(a.length, a.width) for a in actors])
        gap = dist[:-1] - band - size - cfg.obstacle_clearance_m  # > 0: clear of the band now
        keep = gap <= 0.0
        horizon = cfg.horizon_s + cfg.max_prediction_age_s  # hypotheses are re-timed by up to their age
        far = np.flatnonzero(~keep)
        reach = np.array([0.0 if actors[i].kind == "static" else abs(actors[i].v) * horizon for i in far])
        groups: dict[tuple[int, float], list] = {}  # hypotheses of one length and spacing: (row in far, h)
        for j, i in enumerate(far):
            hyps = hypotheses.get(actors[i].id)
            if hyps:
                reach[j] = 0.0
                for h in hyps:
                    n = min(len(h.x), len(h.y))
                    if n:
                        groups.setdefault((n, float(h.dt)), []).append((j, h))
        for (n, dt), items in groups.items():
            rows = np.array([j for j, _ in items])
            hx = np.array([h.x[:n] for _, h in items], dtype=float)  # (G, n)
            hy = np.array([h.y[:n] for _, h in items], dtype=float)
            x0, y0 = ax[far[rows]][:, None], ay[far[rows]][:, None]
            farthest = np.max(np.hypot(hx - x0, hy - y0), axis=1)
            if n >= 2 and dt > 0:  # on at its last speed to the end of the horizon, as the planner extrapolates
                farthest += (
                    np.hypot(hx[:, -1] - hx[:, -2], hy[:, -1] - hy[:, -2]) / dt * max(0.0, horizon - dt * (n - 1))
                )
            np.maximum.at(reach, rows, farthest)
        keep[far] = gap[far] <= reach
        return keep


def _retime(hypotheses: Sequence[Prediction], age: float) -> list[Prediction]:
    """Hypotheses re-sampled so that sample 0 is `age` seconds after theirs (the request's stamp)."""
    out = []
    for h in sorted(hypotheses, key=lambda p: -p.probability)[:MAX_HYPOTHESES]:
        n = min(len(h.x), len(h.y), len(h.yaw), MAX_PREDICTION_SAMPLES)
        if n < 2 or h.dt <= 0:
            continue
        if age <= 1e-9:
            out.append(Prediction(probability=h.probability, dt=h.dt, x=h.x[:n], y=h.y[:n], yaw=h.yaw[:n]))
            continue
        t = h.dt * np.arange(n)
        tq = age + h.dt * np.arange(int((t[-1] - age) / h.dt + 1e-9) + 1)
        if tq.size < 2:
            continue
        yaw = np.interp(tq, t, np.unwrap(h.yaw[:n]))
        out.append(
            Prediction(
                probability=h.probability,
                dt=h.dt,
                x=np.interp(tq, t, h.x[:n]).tolist(),
                y=np.interp(tq, t, h.y[:n]).tolist(),
                yaw=np.arctan2(np.sin(yaw), np.cos(yaw)).tolist(),
            )
        )
    return out
