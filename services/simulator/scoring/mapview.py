"""The map queries the Leaderboard criteria make, answered from :class:`paas.maps.RoadMap`.

scenario_runner asks CARLA for ``map.get_waypoint(location, lane_type=Driving,
project_to_road=True)`` (the nearest lane's centre point, with its road/lane id, width,
yaw and ``is_junction``), walks lanes with ``waypoint.next(1.0)[0]``, and reads stop-sign
trigger volumes.  This module gives the same answers on an OpenDRIVE map:

* :meth:`MapView.waypoint` - nearest lane of a type, its centre point, width and heading;
* :meth:`MapView.walk` - points ahead along the lane graph (successors on the route first);
* :meth:`MapView.stop_signs` - every stop sign (signal type 206) with its stop boxes,
  placed as CARLA's ``UStopSignComponent::InitializeSign`` places them: one square per
  controlled driving lane, half-size 0.9 * lane width / 2, centred at the reference s moved
  one half-size upstream (clamped to the lane section);
* :meth:`MapView.stop_lines` - a traffic light's stop-line segments, one per controlled
  lane: 0.4 lane width either side of the stop point across the lane (RunningRedLightTest).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from paas.maps import LaneKey, LaneMatch, MapLane, RoadMap
from schemas.session import TrafficLight

from .geometry import Point

DRIVING = frozenset({"driving"})
PARKING = frozenset({"parking"})


@dataclass(frozen=True)
class Waypoint:
    """CARLA-style waypoint: the lane-centre point nearest a location, with lane facts."""

    key: LaneKey
    x: float
    y: float
    heading: float
    width: float
    offset: float
    in_junction: bool
    distance: float

    @property
    def road_lane(self) -> tuple[str, int]:
        """(road id, lane id): what CARLA compares (it ignores the lane section)."""
        return self.key.road, self.key.lane


@dataclass(frozen=True)
class StopBox:
    """A stop sign's effect box: centre and half-size (a square, as CARLA builds it)."""

    x: float
    y: float
    half: float


@dataclass(frozen=True)
class StopSign:
    """A stop sign: id, sign position and its stop boxes."""

    id: str
    x: float
    y: float
    boxes: tuple[StopBox, ...]


@dataclass(frozen=True)
class StopLine:
    """One controlled lane of a traffic light: the stop-line segment and the lanes it governs.

    ``lanes`` holds (road, lane) pairs of the controlled lane and its follow-predecessors,
    so a light that names junction connectors (as CARLA/RoadRunner maps do) and one that
    names the approach lane both match an ego still on the approach lane.
    """

    left: Point
    right: Point
    heading: float
    lanes: frozenset[tuple[str, int]]


def _lane_point(lane: MapLane, distance: float) -> tuple[float, float, float, float]:
    """(x, y, heading, width) at arc length ``distance`` along a lane (clamped)."""
    d = min(max(distance, 0.0), lane.length)
    x = float(np.interp(d, lane.distance, lane.x))
    y = float(np.interp(d, lane.distance, lane.y))
    i = int(min(max(np.searchsorted(lane.distance, d, side="right") - 1, 0), len(lane.x) - 1))
    return x, y, float(lane.heading[i]), float(np.interp(d, lane.distance, lane.width))


class MapView:
    """CARLA map queries over a RoadMap (see the module doc)."""

    def __init__(self, road_map: RoadMap, route_lanes: Iterable[str] = ()) -> None:
        self.map = road_map
        self.route_lanes = {k for k in (LaneKey.parse(t) for t in route_lanes) if k is not None}
        self._has_parking = any(l.type in PARKING for l in road_map.lanes.values())
        self._stop_signs: tuple[StopSign, ...] | None = None
        self._stop_lines: dict[tuple, tuple[tuple[StopLine, ...], tuple[float, float] | None]] = {}

    def _waypoint(self, m: LaneMatch) -> Waypoint:
        lane = self.map.lanes[m.key]
        width = float(lane.width[m.index] + m.fraction * (lane.width[m.index + 1] - lane.width[m.index]))
        return Waypoint(m.key, m.x, m.y, m.heading, width, m.offset, lane.in_junction, m.distance)

    def waypoint(self, x: float, y: float, types: frozenset[str] = DRIVING) -> Waypoint | None:
        """``map.get_waypoint(location, project_to_road=True, lane_type=...)``; None if no such lane."""
        if types == PARKING and not self._has_parking:
            return None
        try:
            m = self.map.nearest_lane(x, y, types=types)
        except ValueError:  # the map has no lane of these types
            return None
        return None if m is None else self._waypoint(m)

    def walk(self, wp: Waypoint, step: float, count: int) -> list[Point]:
        """Points ``step`` apart ahead of ``wp`` along its lane and successors (``next(step)[0]``).

        At a fork the successor on the route is taken when there is one.  Stops early at a
        dead end, as scenario_runner's loop does when ``next`` returns nothing.
        """
        key, d = wp.key, wp.distance
        points: list[Point] = []
        hops = 0
        for _ in range(count):
            lane = self.map.lanes[key]
            d += step
            while d > lane.length:
                nxt = [n for n in self.map.graph.successors(key) if self.map.graph.edges[key, n]["kind"] == "follow"]
                hops += 1
                if not nxt or hops > 100:  # dead end (or a degenerate loop of empty lanes)
                    return points
                on_route = [n for n in nxt if n in self.route_lanes]
                d -= lane.length
                key = (on_route or nxt)[0]
                lane = self.map.lanes[key]
            x, y, _, _ = _lane_point(lane, d)
            points.append((x, y))
        return points

    def stop_signs(self) -> tuple[StopSign, ...]:
        """The map's stop signs with their boxes (computed once)."""
        if self._stop_signs is None:
            signs = []
            for sig in self.map.signals_of_kind("stop"):
                boxes = []
                for key in sig.controlled_lanes:
                    box = self._stop_box(sig, key)
                    if box is not None:
                        boxes.append(box)
                if boxes:
                    signs.append(StopSign(sig.id, sig.x, sig.y, tuple(boxes)))
            self._stop_signs = tuple(signs)
        return self._stop_signs

    def _stop_box(self, sig, key: LaneKey) -> StopBox | None:
        lane = self.map.lanes.get(key)
        if lane is None or lane.type != "driving":
            return None
        placement = next((p for p in (*sig.references, sig.placement) if p.road == key.road), sig.placement)
        s_ref = placement.s
        # Road s -> arc length along the lane (lane.s is in driving order, increasing or decreasing).
        order = np.argsort(lane.s)
        s_sorted, d_sorted = lane.s[order], lane.distance[order]
        width = float(np.interp(s_ref, s_sorted, lane.width[order]))
        half = max(0.01, 0.9 * width * 0.5)
        eps = 1e-5
        lo, hi = float(s_sorted[0]) + eps, float(s_sorted[-1]) - eps
        s_box = min(max(s_ref - half if key.lane < 0 else s_ref + half, lo), hi)
        x, y, _, _ = _lane_point(lane, float(np.interp(s_box, s_sorted, d_sorted)))
        return StopBox(x, y, half)

    def stop_lines(self, light: TrafficLight) -> tuple[StopLine, ...]:
        """Stop-line segments of a light (cached per light id, stop points and lanes)."""
        return self.stop_area(light)[0]

    def stop_area(self, light: TrafficLight) -> tuple[tuple[StopLine, ...], tuple[float, float] | None]:
        """The stop lines of a light and the mean of their midpoints (None without lines), cached together."""
        cache_key = (light.id, tuple(light.stop_x), tuple(light.stop_y), tuple(light.lanes))
        area = self._stop_lines.get(cache_key)
        if area is None:
            lines = tuple(self._build_stop_lines(light))
            centre = None
            if lines:
                cx = sum(0.5 * (l.left[0] + l.right[0]) for l in lines) / len(lines)
                cy = sum(0.5 * (l.left[1] + l.right[1]) for l in lines) / len(lines)
                centre = (cx, cy)
            area = self._stop_lines[cache_key] = (lines, centre)
        return area

    def _build_stop_lines(self, light: TrafficLight) -> list[StopLine]:
        keys = [LaneKey.parse(t) for t in light.lanes]
        points = list(zip(light.stop_x, light.stop_y, strict=False))
        lines = []
        for i in range(max(len(keys), len(points))):
            key = keys[i] if i < len(keys) else None
            lane = self.map.lanes.get(key) if key is not None else None
            point = points[i] if i < len(points) else None
            if lane is None and point is not None:  # no usable lane id: the driving lane at the stop point
                wp = self.waypoint(*point)
                lane = self.map.lanes[wp.key] if wp is not None else None
            if lane is None:
                continue
            if point is None:  # no stop point: the controlled lane's entry
                point = (float(lane.x[0]), float(lane.y[0]))
            near = self.map.lanes_near(point[0], point[1], types=frozenset({lane.type}))
            m = next((c for c in near if c.key == lane.key), None)
            if m is not None:
                heading, width = m.heading, self._waypoint(m).width
            else:
                _, _, heading, width = _lane_point(lane, 0.0)
            governed = {(lane.key.road, lane.key.lane)}
            if lane.key in self.map.graph:
                for pred in self.map.graph.predecessors(lane.key):
                    if self.map.graph.edges[pred, lane.key]["kind"] == "follow":
                        governed.add((pred.road, pred.lane))
            nx, ny = -math.sin(heading), math.cos(heading)
            h = 0.4 * width
            left = (point[0] + h * nx, point[1] + h * ny)
            right = (point[0] - h * nx, point[1] - h * ny)
            lines.append(StopLine(left, right, heading, frozenset(governed)))
        return lines
