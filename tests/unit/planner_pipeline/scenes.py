"""Scene builders for the pipeline tests: routes through named lanes, ego poses on them, lights from the map."""

from __future__ import annotations

import math

import msgspec
import numpy as np

from paas.maps import LaneKey, RoadMap, plan_route
from schemas.planner import PlanReply, PlanRequest
from schemas.session import Actor, EgoTruth, GroundTruth, Route, TrafficLight
from services.planner.core.api import handle_plan_bytes
from services.planner.pipeline.core import to_session_route

SESSION = "test-session"


def route_through(road_map: RoadMap, lanes: list[LaneKey], *, back: float, ahead: float) -> Route:
    """The session Route from `back` m before the end of lanes[0] to `ahead` m into lanes[-1]."""
    first, last = road_map.lanes[lanes[0]], road_map.lanes[lanes[-1]]
    i = int(np.searchsorted(first.distance, max(first.length - back, 0.0)))
    j = int(np.searchsorted(last.distance, min(ahead, last.length)))
    j = min(j, len(last.x) - 1)
    planned = plan_route(road_map, (first.x[i], first.y[i], first.heading[i]), (last.x[j], last.y[j]))
    assert tuple(planned.lanes) == tuple(lanes), planned.lanes
    return to_session_route(planned, SESSION, road_map.name)


def pose(route: Route, s: float) -> tuple[float, float, float]:
    """x, y, heading of the route at arc length s."""
    x, y = np.asarray(route.x), np.asarray(route.y)
    cs = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    i = int(np.clip(np.searchsorted(cs, s) - 1, 0, len(x) - 2))
    h = math.atan2(y[i + 1] - y[i], x[i + 1] - x[i])
    return float(np.interp(s, cs, x)), float(np.interp(s, cs, y)), h


def ego_at(route: Route, s: float, v: float = 8.0, lateral: float = 0.0) -> EgoTruth:
    """The ego on the route at arc length s, `lateral` m to its left, heading along it."""
    x, y, h = pose(route, s)
    return EgoTruth(x=x - lateral * math.sin(h), y=y + lateral * math.cos(h), yaw=h, v=v)


def frame(ego: EgoTruth, tick: int = 1, stamp: float | None = None, actors=(), lights=()) -> GroundTruth:
    """A GroundTruth frame of the test session."""
    return GroundTruth(
        session=SESSION,
        tick=tick,
        stamp=0.05 * tick if stamp is None else stamp,
        ego=ego,
        actors=list(actors),
        traffic_lights=list(lights),
    )


def light(road_map: RoadMap, signal_id: str, state: str) -> TrafficLight:
    """A TrafficLight as a simulator would send it: the map signal's controlled lanes, stop points at their entries."""
    (sig,) = [s for s in road_map.signals if s.id == signal_id]
    lanes = sig.controlled_lanes
    return TrafficLight(
        id=sig.id,
        state=state,
        x=sig.x,
        y=sig.y,
        stop_x=[float(road_map.lanes[k].x[0]) for k in lanes],
        stop_y=[float(road_map.lanes[k].y[0]) for k in lanes],
        lanes=[k.name for k in lanes],
    )


def actor(route: Route, s: float, lateral: float = 0.0, *, kind="vehicle", v=0.0, oid="a1", **kw) -> Actor:
    """An actor on the route at arc length s, `lateral` m to its left, heading along it."""
    x, y, h = pose(route, s)
    return Actor(id=oid, kind=kind, x=x - lateral * math.sin(h), y=y + lateral * math.cos(h), yaw=h, v=v, **kw)


def plan(request: PlanRequest) -> PlanReply:
    """The real planner's answer, through the same bytes-in/bytes-out entry point the service uses."""
    return msgspec.msgpack.decode(handle_plan_bytes(msgspec.msgpack.encode(request)), type=PlanReply)


def path_xy(request: PlanRequest) -> np.ndarray:
    return np.column_stack([request.reference_path.x, request.reference_path.y])


def distance_to_lane(road_map: RoadMap, key: LaneKey, xy: np.ndarray) -> np.ndarray:
    """Distance of each point to the lane's centreline samples (dense enough at 0.5 m)."""
    lane = road_map.lanes[key]
    pts = np.column_stack([lane.x, lane.y])
    return np.min(np.hypot(*(xy[:, None, :] - pts[None, :, :]).transpose(2, 0, 1)), axis=1)


def distance_to_polyline(px: np.ndarray, py: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distance of each point to the polyline (px, py), segments included."""
    ax, ay = px[:-1][None, :], py[:-1][None, :]
    dx, dy = np.diff(px)[None, :], np.diff(py)[None, :]
    x, y = xy[:, :1], xy[:, 1:2]
    t = np.clip(((x - ax) * dx + (y - ay) * dy) / np.maximum(dx * dx + dy * dy, 1e-12), 0.0, 1.0)
    return np.hypot(x - (ax + t * dx), y - (ay + t * dy)).min(axis=1)
