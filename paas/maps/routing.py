"""Global route planning on the lane graph (the CARLA Leaderboard "global plan").

:func:`plan_route` projects the start pose onto the nearest lane whose
heading matches, the goal point onto the lanes around it, runs Dijkstra
(networkx) over the lane graph of :mod:`paas.maps.graph`, and turns the lane
sequence into one dense reference polyline resampled at a uniform step with
per-point heading, arc length, lane, width and speed limit.

Lane changes are edges between parallel lanes of one lane section.  Since
those lanes share the section's s-grid sample-for-sample, a run of lanes
joined by lane changes is drawn over the run's s-range by blending from one
lane's centreline to the next with a smoothstep over ``lane_change_length``
metres, centred in the run; the manoeuvre is reported in
:attr:`Route.lane_changes` and flagged per point.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import networkx as nx
import numpy as np

from paas.maps.errors import RoutingError
from paas.maps.geometry import wrap_angle
from paas.maps.lanes import MapLane
from paas.maps.model import LaneKey
from paas.maps.roadmap import LaneMatch, RoadMap


@dataclass(frozen=True)
class LaneChange:
    """A lane change in a route: from/to lanes and the polyline index range of the manoeuvre."""

    from_lane: LaneKey
    to_lane: LaneKey
    start_index: int
    end_index: int


@dataclass(frozen=True, eq=False)
class Route:
    """A planned route: lane sequence plus a dense polyline (arrays of length N).

    ``s`` is arc length from the start; ``lane_index`` indexes ``lanes``;
    ``road``/``lane_id`` name the lane each point belongs to; ``width`` is
    the lane width, ``speed_limit`` m/s (NaN where the map gives none);
    ``lane_change`` flags points inside a lane-change manoeuvre.
    """

    lanes: tuple[LaneKey, ...]
    lane_changes: tuple[LaneChange, ...]
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    s: np.ndarray
    lane_index: np.ndarray
    road: np.ndarray
    lane_id: np.ndarray
    width: np.ndarray
    speed_limit: np.ndarray
    lane_change: np.ndarray
    cost: float

    @property
    def length(self) -> float:
        """Route length in metres."""
        return float(self.s[-1])


@dataclass
class _Piece:
    """Raw (not yet resampled) polyline of one run of lanes."""

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    width: np.ndarray
    speed: np.ndarray
    lane_index: np.ndarray
    changing: np.ndarray
    change_windows: list[tuple[int, int, float, float]]  # (from idx, to idx, start dist, end dist)


def _interp(lane_arr: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.interp(u, np.arange(len(lane_arr)), lane_arr)


def _interp_angle(lane_heading: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.interp(u, np.arange(len(lane_heading)), np.unwrap(lane_heading))


def _run_piece(lanes: list[MapLane], first_index: int, u0: float, u1: float, change_length: float) -> _Piece:
    """Polyline over grid parameter [u0, u1] of a run of parallel lanes (see module doc)."""
    inner = np.arange(math.floor(u0) + 1, math.ceil(u1))
    u = np.concatenate(([u0], inner[(inner > u0) & (inner < u1)], [u1])) if u1 > u0 else np.array([u0])
    xs = np.array([_interp(l.x, u) for l in lanes])
    ys = np.array([_interp(l.y, u) for l in lanes])
    hs = np.array([_interp_angle(l.heading, u) for l in lanes])
    ws = np.array([_interp(l.width, u) for l in lanes])
    vs = np.array([_interp(l.speed, u) for l in lanes])
    k = len(lanes) - 1
    if k == 0:
        zeros = np.zeros(len(u), dtype=int)
        return _Piece(xs[0], ys[0], hs[0], ws[0], vs[0], zeros + first_index, zeros.astype(bool), [])
    along = _interp(lanes[0].distance, u) - _interp(lanes[0].distance, np.array([u0]))[0]
    total = float(along[-1]) if len(along) else 0.0
    sub = total / k
    window = min(change_length, 0.8 * sub) if sub > 0 else 0.0
    j = np.zeros(len(u), dtype=int)
    alpha = np.zeros(len(u))
    windows = []
    for c in range(k):
        mid = (c + 0.5) * sub
        a, b = mid - window / 2, mid + window / 2
        windows.append((first_index + c, first_index + c + 1, a, b))
        after = along >= a if c else np.ones(len(u), dtype=bool)
        j[after] = c
        r = np.clip((along - a) / window, 0.0, 1.0) if window > 0 else (along >= mid).astype(float)
        alpha[after] = (r * r * (3.0 - 2.0 * r))[after]
    idx = np.arange(len(u))
    nxt = np.minimum(j + 1, k)

    def blend(arr: np.ndarray) -> np.ndarray:
        return arr[j, idx] + alpha * (arr[nxt, idx] - arr[j, idx])

    x, y = blend(xs), blend(ys)
    heading = blend(hs)
    changing = (alpha > 0.0) & (alpha < 1.0)
    if changing.any() and len(u) > 2:
        dx, dy = np.gradient(x), np.gradient(y)
        heading = np.where(changing, np.arctan2(dy, dx), heading)
    lane_index = first_index + np.where(alpha < 0.5, j, nxt)
    return _Piece(x, y, heading, blend(ws), blend(vs), lane_index, changing, windows)


def _goal_candidates(roadmap: RoadMap, x: float, y: float, yaw: float | None) -> list[LaneMatch]:
    """The nearest lane plus every lane whose surface contains the goal point.

    A projection clamped to a lane's start or end (the point lies beyond the
    lane) does not count as containing it.
    """
    matches = roadmap.lanes_near(x, y, yaw)
    keep = matches[:1]
    for m in matches[1:]:
        half_width = 0.5 * float(roadmap.lanes[m.key].width[m.index])
        beyond = math.sqrt(max(0.0, m.offset**2 - m.lateral**2))
        if abs(m.lateral) <= half_width + 0.25 and beyond < 0.25:
            keep.append(m)
    return keep


def _edge_kinds(graph: nx.DiGraph, path: list[LaneKey]) -> list[str]:
    return [graph.edges[a, b]["kind"] for a, b in itertools.pairwise(path)]


def _short_run_penalty(roadmap: RoadMap, path: list[LaneKey], start: LaneMatch, goal: LaneMatch, room: float):
    """Extra cost for a first/last run whose lane changes get less than ``room`` metres each."""
    kinds = _edge_kinds(roadmap.graph, path)
    first_changes = next((i for i, k in enumerate(kinds) if k == "follow"), len(kinds))
    if first_changes == len(kinds):  # the whole path is one run
        return max(0.0, room * first_changes - (goal.distance - start.distance)) * 2.0
    last_changes = next(i for i, k in enumerate(reversed(kinds)) if k == "follow")
    penalty = max(0.0, room * first_changes - (roadmap.lanes[path[0]].length - start.distance))
    penalty += max(0.0, room * last_changes - goal.distance)
    return 2.0 * penalty


def _best_path(
    roadmap: RoadMap, start: LaneMatch, goals: list[LaneMatch], room: float
) -> tuple[list[LaneKey], LaneMatch, float]:
    """Cheapest lane sequence to any goal candidate.

    Cost in metres: distance still to drive on the start run, the lanes paid
    by the graph's follow edges, only the part of the last run up to the goal,
    lane-change costs, plus penalties for cramped lane changes and for goal
    lanes far from the goal point.
    """
    graph = roadmap.graph
    dist, paths = nx.single_source_dijkstra(graph, start.key, weight="weight")
    remaining = roadmap.lanes[start.key].length - start.distance
    best: tuple[float, list[LaneKey], LaneMatch] | None = None
    for goal in goals:
        options: list[tuple[float, list[LaneKey]]] = []
        if goal.key in dist:
            path = paths[goal.key]
            kinds = _edge_kinds(graph, path)
            if "follow" not in kinds:  # only lane changes: the goal must lie ahead
                if goal.index + goal.fraction >= start.index + start.fraction:
                    options.append((dist[goal.key] + goal.distance - start.distance, path))
            else:
                last_follow = len(kinds) - 1 - kinds[::-1].index("follow")
                paid = roadmap.lanes[path[last_follow + 1]].length
                options.append((remaining + dist[goal.key] - paid + goal.distance, path))
        # Going round: enter the goal lane from a follow-predecessor.
        for pred in graph.predecessors(goal.key):
            if graph.edges[pred, goal.key]["kind"] == "follow" and pred in dist and pred != goal.key:
                options.append((remaining + dist[pred] + goal.distance, [*paths[pred], goal.key]))
        for cost, path in options:
            cost += 2.0 * goal.offset + _short_run_penalty(roadmap, path, start, goal, room)
            if best is None or cost < best[0]:
                best = (cost, path, goal)
    if best is None:
        raise RoutingError(f"no route from lane {start.key} to any lane near the goal")
    return best[1], best[2], best[0]


def plan_route(
    roadmap: RoadMap,
    start: tuple[float, float, float],
    goal: tuple[float, float] | tuple[float, float, float],
    *,
    step: float | None = None,
    lane_change_length: float = 30.0,
    max_start_heading_error: float = math.pi / 3,
) -> Route:
    """Route from a start pose (x, y, yaw) to a goal (x, y[, yaw]) in the map frame.

    The start lane is the nearest drivable lane within
    ``max_start_heading_error`` of ``yaw``; the goal lane the cheapest to
    reach among the lanes containing the goal point (plus the nearest one).
    The polyline is resampled every ``step`` metres (default: the map's
    sampling step), so consecutive points are never more than ``step`` apart
    along the path.  Raises :class:`RoutingError` when no route exists.
    """
    step = roadmap.step if step is None else step
    sx, sy, syaw = start
    start_match = roadmap.nearest_lane(sx, sy, syaw, max_heading_error=max_start_heading_error)
    if start_match is None:
        raise RoutingError(f"no drivable lane near start ({sx:.1f}, {sy:.1f}) heading {syaw:.2f} rad")
    goal_yaw = goal[2] if len(goal) > 2 else None
    goals = _goal_candidates(roadmap, goal[0], goal[1], goal_yaw)
    if not goals:
        raise RoutingError(f"no drivable lane near goal ({goal[0]:.1f}, {goal[1]:.1f})")
    path, goal_match, cost = _best_path(roadmap, start_match, goals, lane_change_length)

    # Split the lane sequence into runs joined by lane changes.
    runs: list[list[int]] = [[0]]
    for i in range(1, len(path)):
        if roadmap.graph.edges[path[i - 1], path[i]]["kind"] == "lane_change":
            runs[-1].append(i)
        else:
            runs.append([i])
    pieces = []
    for r, run in enumerate(runs):
        lanes = [roadmap.lanes[path[i]] for i in run]
        u0 = start_match.index + start_match.fraction if r == 0 else 0.0
        u1 = goal_match.index + goal_match.fraction if r == len(runs) - 1 else len(lanes[0].x) - 1.0
        pieces.append(_run_piece(lanes, run[0], u0, max(u0, u1), lane_change_length))
    return _resample(tuple(path), pieces, roadmap, step, cost)


def _resample(path: tuple[LaneKey, ...], pieces: list[_Piece], roadmap: RoadMap, step: float, cost: float):
    x = np.concatenate([p.x for p in pieces])
    y = np.concatenate([p.y for p in pieces])
    # Arc length over all raw points (duplicated joints add zero length).
    dist_all = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))))
    piece_start = np.cumsum([0] + [len(p.x) for p in pieces[:-1]])
    keep = np.concatenate(([True], np.diff(dist_all) > 1e-6))
    dist = dist_all[keep]
    x, y = x[keep], y[keep]
    heading = np.unwrap(np.concatenate([p.heading for p in pieces]))[keep]
    width = np.concatenate([p.width for p in pieces])[keep]
    speed = np.concatenate([p.speed for p in pieces])[keep]
    lane_index = np.concatenate([p.lane_index for p in pieces])[keep]
    changing = np.concatenate([p.changing for p in pieces])[keep]
    n = max(2, math.ceil(dist[-1] / step - 1e-9) + 1) if dist[-1] > 0 else 1
    s = np.linspace(0.0, dist[-1], n)
    prev = np.clip(np.searchsorted(dist, s, side="right") - 1, 0, len(dist) - 1)

    changes = []
    for p, first in zip(pieces, piece_start, strict=True):
        d0 = dist_all[first]
        for fi, ti, a, b in p.change_windows:
            i0 = min(int(np.searchsorted(s, d0 + a, side="left")), n - 1)
            i1 = min(max(int(np.searchsorted(s, d0 + b, side="right")) - 1, i0), n - 1)
            changes.append(LaneChange(path[fi], path[ti], i0, i1))
    flag = np.zeros(n, dtype=bool)
    for c in changes:
        flag[c.start_index : c.end_index + 1] = True

    speed_r = np.interp(s, dist, speed)
    known = ~np.isnan(speed)
    if known.any() and not known.all():
        # Connecting roads often have no speed record: carry the last known limit forward.
        idx = np.where(known, np.arange(len(speed)), 0)
        np.maximum.accumulate(idx, out=idx)
        filled = speed[idx]
        first = int(np.argmax(known))
        filled[:first] = speed[first]
        speed_r = np.interp(s, dist, filled)
    li = lane_index[prev]
    return Route(
        lanes=path,
        lane_changes=tuple(changes),
        x=np.interp(s, dist, x),
        y=np.interp(s, dist, y),
        heading=wrap_angle(np.interp(s, dist, heading)),
        s=s,
        lane_index=li,
        road=np.array([path[i].road for i in li], dtype=object),
        lane_id=np.array([path[i].lane for i in li], dtype=int),
        width=np.interp(s, dist, width),
        speed_limit=speed_r,
        lane_change=flag | changing[prev],
        cost=cost,
    )
