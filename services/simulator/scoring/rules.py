"""CARLA Leaderboard 1.0 penalties and the per-criterion state machines.

Sources (read, not copied): ``leaderboard/utils/statistics_manager.py`` (penalties, how
events become scores), ``leaderboard/scenarios/route_scenario.py`` (which criteria a
route runs, with which parameters, and the route timeout) and scenario_runner's
``srunner/scenariomanager/scenarioatomics/atomic_criteria.py`` of the Leaderboard 1.0
era: ``CollisionTest``, ``RouteCompletionTest``, ``OutsideRouteLanesTest``,
``RunningRedLightTest``, ``RunningStopTest``, ``InRouteTest`` and
``ActorSpeedAboveThresholdTest``; plus CARLA's ``StopSignComponent.cpp`` for where stop
boxes lie (see :mod:`.mapview`).

Each rule is a small state machine fed one :class:`Frame` per 0.05 s tick, in the order
route_scenario lists the criteria; it returns the infractions it detects.  Route progress
(the windowed projection onto the route) is computed once per tick by the keeper and
shared through the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from schemas.session import Actor, EgoTruth, Infraction, TrafficLight
from services.simulator.world.buildings import POLE, StaticBoxes

from .geometry import (
    Point,
    RoutePath,
    angle_deg_mod360,
    box_corners,
    box_overlaps_many,
    boxes_overlap,
    point_in_box_axis_aligned,
    segments_intersect,
)
from .mapview import PARKING, MapView, StopSign, Waypoint

# statistics_manager.py (Leaderboard 1.0): multiplicative factors of the infraction penalty.
PENALTY_COLLISION_PEDESTRIAN = 0.50
PENALTY_COLLISION_VEHICLE = 0.60
PENALTY_COLLISION_STATIC = 0.65
PENALTY_TRAFFIC_LIGHT = 0.70
PENALTY_STOP = 0.80
PENALTIES: dict[str, float] = {
    "collision_pedestrian": PENALTY_COLLISION_PEDESTRIAN,
    "collision_vehicle": PENALTY_COLLISION_VEHICLE,
    "collision_layout": PENALTY_COLLISION_STATIC,
    "red_light": PENALTY_TRAFFIC_LIGHT,
    "stop_sign": PENALTY_STOP,
}

# route_scenario.py: timeout = int(SECONDS_GIVEN_PER_METERS * route length + INITIAL_SECONDS_DELAY).
SECONDS_GIVEN_PER_METERS = 0.8
INITIAL_SECONDS_DELAY = 5.0

# CollisionTest
MIN_AREA_OF_COLLISION = 3.0  # m: a new contact this close to a registered one is ignored
MAX_AREA_OF_COLLISION = 5.0  # m: registered contacts farther than this from the ego are forgotten
MAX_ID_TIME = 5.0  # s: how long the last collided actor id is remembered

# RouteCompletionTest
COMPLETION_DISTANCE = 10.0  # m (DISTANCE_THRESHOLD) from the last route point
COMPLETION_PERCENT = 99.0  # % of the route needed before the distance test counts

# InRouteTest as route_scenario builds it (offroad_max=30, offroad_min defaults to half)
OFFROAD_MAX = 30.0  # m: farther than this from the route ends it ("route_deviation")
OFFROAD_MIN = 15.0  # m: beyond this the progress made counts as driven off the route
MAX_ROUTE_PERCENTAGE = 30.0  # %: driving more than this of the route off it also ends it

# OutsideRouteLanesTest
ALLOWED_OUT_DISTANCE = 1.3  # m beyond the half lane width
MAX_ALLOWED_VEHICLE_ANGLE = 120.0  # deg between ego yaw and lane after leaving a junction
MAX_ALLOWED_WAYPOINT_ANGLE = 150.0  # deg jump of lane direction = entering/leaving an opposite lane

# RunningRedLightTest
DISTANCE_LIGHT = 15.0  # m from the light's stop area
STOP_LINE_HALF_WIDTH = 0.4  # x lane width either side of the stop point

# RunningStopTest
STOP_PROXIMITY = 50.0  # m from the sign (PROXIMITY_THRESHOLD)
STOP_SPEED = 0.1  # m/s counts as stopped (SPEED_THRESHOLD)
STOP_WAYPOINT_STEP = 1.0  # m between look-ahead points
STOP_LOOKAHEAD = 20  # look-ahead points (multi_step)

# ActorSpeedAboveThresholdTest("AgentBlockedTest") as route_scenario builds it
BLOCKED_SPEED = 0.1  # m/s
BLOCKED_TIME = 180.0  # s below it ends the route ("agent_blocked")


def route_timeout(length: float) -> float:
    """Route timeout in seconds as ``RouteScenario._estimate_route_timeout``: int(0.8 s/m * L + 5 s)."""
    return float(int(SECONDS_GIVEN_PER_METERS * length + INITIAL_SECONDS_DELAY))


def collision_kind(actor_kind: str) -> str:
    """CollisionTest's classes: walker -> pedestrian; vehicle or cyclist (bikes are CARLA vehicles) -> vehicle;
    static prop -> layout."""
    if actor_kind == "pedestrian":
        return "collision_pedestrian"
    if actor_kind in ("vehicle", "cyclist"):
        return "collision_vehicle"
    return "collision_layout"


@dataclass(frozen=True)
class Frame:
    """One tick as the criteria see it.

    ``t`` is GameTime (sim seconds since the route started); ``stamp`` the session stamp
    written into infractions.  ``wp`` is the ego's driving-lane waypoint; ``route_s`` the
    monotone route progress after this tick, ``route_ds`` the progress made this tick and
    ``route_dist`` the ego's distance from the route inside the progress window.
    """

    stamp: float
    t: float
    ego: EgoTruth
    actors: list[Actor]
    lights: list[TrafficLight]
    wp: Waypoint | None
    route_s: float
    route_ds: float
    route_dist: float

    @property
    def forward(self) -> Point:
        """Unit vector of the ego's yaw."""
        return math.cos(self.ego.yaw), math.sin(self.ego.yaw)


def _infraction(kind: str, f: Frame, x: float, y: float, detail: str, actor: str | None = None) -> Infraction:
    penalty = PENALTIES.get(kind, 1.0)
    return Infraction(kind=kind, stamp=f.stamp, x=x, y=y, actor=actor, penalty=penalty, detail=detail)  # type: ignore[arg-type]


@dataclass
class CollisionRule:
    """CollisionTest: one event per contact, with the Leaderboard's de-duplication.

    A contact is the ego box overlapping an actor box on a tick (CARLA's collision sensor
    reports every tick of a contact).  It is ignored when the actor is the last one
    counted less than 5 s ago (MAX_ID_TIME), or when the ego is within 3 m of where a
    counted collision happened (MIN_AREA_OF_COLLISION; those places are forgotten once
    the ego is more than 5 m away).  As in CARLA, the area rule also swallows a second
    actor hit on the same tick; simultaneous contacts are taken in ``actors`` order.

    ``statics`` are the map's roadside buildings and poles (:mod:`services.simulator.world.buildings`,
    what the LiDAR and camera see): CARLA's collision sensor reports hitting them as an other actor
    of type ``static.*``, which CollisionTest counts as a layout collision (penalty 0.65), with
    the same de-duplication.  Per tick a KD-tree of their centres gives the few within reach of the
    ego, and one vectorised separating-axis test decides them; they come after the actors.
    """

    registered: list[Point] = field(default_factory=list)
    last_id: str | None = None
    collision_time: float = 0.0
    statics: StaticBoxes | None = None
    _tree: cKDTree | None = field(default=None, repr=False)
    _reach: float = field(default=0.0, repr=False)

    def __post_init__(self) -> None:
        if self.statics is not None and self.statics.n:
            self._tree = cKDTree(np.column_stack((self.statics.x, self.statics.y)))
            self._reach = float(0.5 * np.hypot(self.statics.length, self.statics.width).max())

    def update(self, f: Frame) -> list[Infraction]:
        ego = f.ego
        found: list[Infraction] = []
        ego_box: list[Point] | None = None
        ego_r = 0.5 * math.hypot(ego.length, ego.width)
        for actor in f.actors:
            if math.hypot(actor.x - ego.x, actor.y - ego.y) > ego_r + 0.5 * math.hypot(actor.length, actor.width):
                continue
            ego_box = ego_box or box_corners(ego.x, ego.y, ego.yaw, ego.length, ego.width)
            if boxes_overlap(ego_box, box_corners(actor.x, actor.y, actor.yaw, actor.length, actor.width)):
                event = self._count(f, collision_kind(actor.kind), actor.id, actor.kind)
                if event is not None:
                    found.append(event)
        if self._tree is not None and self.statics is not None:
            near = self._tree.query_ball_point((ego.x, ego.y), ego_r + self._reach)
            if near:
                st = self.statics
                k = np.sort(np.asarray(near, dtype=np.int64))
                ego_box = ego_box or box_corners(ego.x, ego.y, ego.yaw, ego.length, ego.width)
                hit = k[box_overlaps_many(ego_box, st.x[k], st.y[k], st.yaw[k], st.length[k], st.width[k])]
                for i in hit:
                    kind = "pole" if st.kind[i] == POLE else "building"
                    event = self._count(f, "collision_layout", f"{kind}-{int(i)}", f"static.{kind}")
                    if event is not None:
                        found.append(event)
        # CollisionTest.update(): forget far contact places and, after MAX_ID_TIME, the last id.
        self.registered = [
            p for p in self.registered if math.hypot(ego.x - p[0], ego.y - p[1]) <= MAX_AREA_OF_COLLISION
        ]
        if self.last_id is not None and f.t - self.collision_time > MAX_ID_TIME:
            self.last_id = None
        return found

    def _count(self, f: Frame, kind: str, actor_id: str, type_id: str) -> Infraction | None:
        ego = f.ego
        if self.last_id == actor_id:
            return None
        if any(math.hypot(ego.x - p[0], ego.y - p[1]) <= MIN_AREA_OF_COLLISION for p in self.registered):
            return None
        self.collision_time = f.t
        self.registered.append((ego.x, ego.y))
        self.last_id = actor_id
        detail = (
            f"Agent collided against object with type={type_id} and id={actor_id} "
            f"at (x={ego.x:.3f}, y={ego.y:.3f}) at t={f.t:.2f}"
        )
        return _infraction(kind, f, ego.x, ego.y, detail, actor_id)


@dataclass
class RouteCompletionRule:
    """RouteCompletionTest: percentage of the route passed; done above 99 % within 10 m of the end."""

    path: RoutePath
    percent: float = 0.0
    completed: bool = False

    def update(self, f: Frame) -> bool:
        length = self.path.length
        self.percent = 100.0 if length <= 0 else 100.0 * f.route_s / length
        ex, ey = self.path.end
        near_end = math.hypot(f.ego.x - ex, f.ego.y - ey) < COMPLETION_DISTANCE
        if (self.percent > COMPLETION_PERCENT or length <= 0) and near_end:
            self.percent = 100.0
            self.completed = True
        return self.completed


@dataclass
class InRouteRule:
    """InRouteTest: the route ends when the ego is 30 m or more from it, or has driven more than
    30 % of the route length while 15-30 m from it."""

    path: RoutePath
    out_route_distance: float = 0.0

    def update(self, f: Frame) -> Infraction | None:
        off = f.route_dist >= OFFROAD_MAX
        if not off and f.route_ds > 0 and f.route_dist >= OFFROAD_MIN:
            self.out_route_distance += f.route_ds
            if self.path.length > 0 and 100.0 * self.out_route_distance / self.path.length > MAX_ROUTE_PERCENTAGE:
                off = True
        if not off:
            return None
        detail = f"Agent deviated from the route at (x={f.ego.x:.3f}, y={f.ego.y:.3f}) at t={f.t:.2f}"
        return _infraction("route_deviation", f, f.ego.x, f.ego.y, detail)


@dataclass
class OutsideRouteLanesRule:
    """OutsideRouteLanesTest: share of the route progress made off the driving lanes or in an
    opposite-direction lane; it becomes one infraction with penalty 1 - percentage / 100.

    Off the lanes: the ego centre is more than half a lane width + 1.3 m from the nearest
    driving (or parking) lane centre.  Wrong lane: never inside junctions; on a change of
    (road, lane) after a junction, when the ego yaw is 120 deg or more off the new lane;
    otherwise a lane-direction jump of 150-210 deg toggles the state (entering or leaving
    an opposite lane) and any other change clears it.
    """

    view: MapView
    outside_active: bool = False
    wrong_active: bool = False
    last_lane: tuple[str, int] | None = None
    pre_wp: Waypoint | None = None
    total_distance: float = 0.0
    wrong_distance: float = 0.0
    first: Point | None = None

    def update(self, f: Frame) -> None:
        wp = f.wp
        if wp is None:
            return
        self._outside(f, wp)
        self._wrong_lane(f, wp)
        self.total_distance += f.route_ds
        if self.outside_active or self.wrong_active:
            self.wrong_distance += f.route_ds
            if self.first is None and f.route_ds > 0:
                self.first = (f.ego.x, f.ego.y)

    def _outside(self, f: Frame, wp: Waypoint) -> None:
        park = self.view.waypoint(f.ego.x, f.ego.y, PARKING)
        if park is not None and wp.offset >= park.offset:
            distance, width = park.offset, park.width
        else:
            distance, width = wp.offset, wp.width
        self.outside_active = distance > width / 2 + ALLOWED_OUT_DISTANCE

    def _wrong_lane(self, f: Frame, wp: Waypoint) -> None:
        pre = self.pre_wp or wp  # the criterion starts from the ego's waypoint at spawn
        if wp.in_junction:
            self.wrong_active = False
        elif self.last_lane != wp.road_lane:
            if pre.in_junction:
                angle = angle_deg_mod360(wp.heading, f.ego.yaw)
                self.wrong_active = not (angle < MAX_ALLOWED_VEHICLE_ANGLE or angle > 360.0 - MAX_ALLOWED_VEHICLE_ANGLE)
            else:
                jump = angle_deg_mod360(pre.heading, wp.heading)
                if MAX_ALLOWED_WAYPOINT_ANGLE <= jump <= 360.0 - MAX_ALLOWED_WAYPOINT_ANGLE:
                    self.wrong_active = not self.wrong_active
                else:
                    self.wrong_active = False
        self.last_lane = wp.road_lane
        self.pre_wp = wp

    @property
    def percentage(self) -> float:
        """Percent of the route progress made outside route lanes (0 until any)."""
        if self.wrong_distance <= 0 or self.total_distance <= 0:
            return 0.0
        return 100.0 * self.wrong_distance / self.total_distance

    def infraction(self, stamp: float) -> Infraction | None:
        """The route's single outside-lanes event (registered when the criterion terminates)."""
        if self.wrong_distance <= 0:
            return None
        pct = self.percentage
        x, y = self.first or (0.0, 0.0)
        return Infraction(
            kind="outside_route_lanes",
            stamp=stamp,
            x=x,
            y=y,
            penalty=max(0.0, 1.0 - pct / 100.0),
            detail=(
                f"Agent went outside its route lanes for about {self.wrong_distance:.3f} meters "
                f"({pct:.2f}% of the completed route)"
            ),
        )


@dataclass
class RedLightRule:
    """RunningRedLightTest: the ego's tail crosses the stop line of a red light governing its lane.

    The Leaderboard tests the segment from 0.8 half-lengths behind the ego centre to 1 m
    behind its rear (so a run is registered once the car is almost through the line)
    against the stop line (0.4 lane width either side of the stop point, across the lane),
    with the light red, its stop area within 15 m of the ego, the lane at the far tail point
    governed by the light and the ego facing the lane's direction.  The light last run is
    skipped.  Beyond the Leaderboard: above 29 m/s (1.45 m per tick) consecutive tail
    segments leave gaps, so the segment is stretched back over the gap to the previous
    tick's near tail point; below that speed nothing changes.
    """

    view: MapView
    last_red_light_id: str | None = None
    prev_tail_close: Point | None = None

    def update(self, f: Frame) -> list[Infraction]:
        ego = f.ego
        fx, fy = f.forward
        half = 0.5 * ego.length
        tail_close = (ego.x - 0.8 * half * fx, ego.y - 0.8 * half * fy)
        tail_far = (ego.x - (half + 1.0) * fx, ego.y - (half + 1.0) * fy)
        start = tail_far
        prev = self.prev_tail_close
        if prev is not None and (tail_far[0] - prev[0]) * fx + (tail_far[1] - prev[1]) * fy > 0:
            start = prev  # last tick's segment ended behind this one's start: cover the gap
        self.prev_tail_close = tail_close
        found: list[Infraction] = []
        tail_wp: Waypoint | None = None
        for light in f.lights:
            if self.last_red_light_id is not None and light.id == self.last_red_light_id:
                continue
            lines, centre = self.view.stop_area(light)
            if centre is None:
                continue
            if math.hypot(centre[0] - ego.x, centre[1] - ego.y) > DISTANCE_LIGHT or light.state != "red":
                continue
            tail_wp = tail_wp or self.view.waypoint(*tail_far)
            if tail_wp is None:
                continue
            for line in lines:
                facing = fx * math.cos(line.heading) + fy * math.sin(line.heading) > 0
                if (
                    facing
                    and tail_wp.road_lane in line.lanes
                    and segments_intersect(start, tail_close, line.left, line.right)
                ):
                    detail = f"Agent ran a red light {light.id} at (x={light.x:.3f}, y={light.y:.3f}) at t={f.t:.2f}"
                    found.append(_infraction("red_light", f, light.x, light.y, detail, light.id))
                    self.last_red_light_id = light.id
                    break
        return found


@dataclass
class StopSignRule:
    """RunningStopTest: inside a stop sign's area the ego must get below 0.1 m/s before leaving it.

    A sign becomes the target when the ego faces its lane's direction and the ego position
    or one of 20 points 1 m apart ahead along its lane lies in one of the sign's stop boxes
    (within 50 m of the sign).  From the next tick on: speed < 0.1 m/s marks the stop done;
    the ego centre inside a box marks it affected; once no look-ahead point is in a box the
    sign is released, with an infraction when it was affected and no stop was made.
    Scenario_runner tests the ego centre against a box of the trigger volume's size centred
    at the *sign actor's* location, which on OpenDRIVE-placed signs (kerbside) is never
    reached; this rule uses the stop boxes themselves, the evident intent.
    """

    view: MapView
    target: StopSign | None = None
    stop_completed: bool = False
    affected: bool = False
    _points: list[Point] | None = field(default=None, repr=False)

    def _inside(self, x: float, y: float, sign: StopSign) -> bool:
        return any(point_in_box_axis_aligned(x, y, b.x, b.y, b.half, b.half) for b in sign.boxes)

    def _affects(self, f: Frame, sign: StopSign) -> bool:
        if f.wp is None or math.hypot(sign.x - f.ego.x, sign.y - f.ego.y) > STOP_PROXIMITY:
            return False
        if self._points is None:  # the ego position and the look-ahead along its lane, once per tick
            self._points = [(f.ego.x, f.ego.y), *self.view.walk(f.wp, STOP_WAYPOINT_STEP, STOP_LOOKAHEAD)]
        return any(self._inside(x, y, sign) for x, y in self._points)

    def update(self, f: Frame) -> Infraction | None:
        self._points = None
        if self.target is None:
            self.target = self._scan(f)
            return None
        if not self.stop_completed and abs(f.ego.v) < STOP_SPEED:
            self.stop_completed = True
        if not self.affected and self._inside(f.ego.x, f.ego.y, self.target):
            self.affected = True
        event = None
        if not self._affects(f, self.target):
            if self.affected and not self.stop_completed:
                sign = self.target
                detail = f"Agent ran a stop with id={sign.id} at (x={sign.x:.3f}, y={sign.y:.3f}) at t={f.t:.2f}"
                event = _infraction("stop_sign", f, sign.x, sign.y, detail, sign.id)
            self.target, self.stop_completed, self.affected = None, False, False
        return event

    def _scan(self, f: Frame) -> StopSign | None:
        wp = f.wp
        if wp is None:
            return None
        fx, fy = f.forward
        if fx * math.cos(wp.heading) + fy * math.sin(wp.heading) <= 0:  # wrong-way driving: ignore stops
            return None
        return next((sign for sign in self.view.stop_signs() if self._affects(f, sign)), None)


@dataclass
class BlockedRule:
    """ActorSpeedAboveThresholdTest (AgentBlockedTest): below 0.1 m/s for more than 180 s ends the route."""

    last_valid: float | None = None

    def update(self, f: Frame) -> Infraction | None:
        if abs(f.ego.v) < BLOCKED_SPEED and self.last_valid is not None:
            if f.t - self.last_valid > BLOCKED_TIME:
                detail = f"Agent got blocked at (x={f.ego.x:.3f}, y={f.ego.y:.3f})"
                return _infraction("agent_blocked", f, f.ego.x, f.ego.y, detail)
            return None
        self.last_valid = f.t
        return None
