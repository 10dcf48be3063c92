"""The loaded map: parsed OpenDRIVE plus sampled lanes, lane graph, signals and crosswalks.

:func:`load_map` is the entry point for services.  Everything is computed
once at load time (vectorised sampling, see :mod:`paas.maps.lanes`); queries
such as :meth:`RoadMap.nearest_lane` use a KD-tree over lane samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from paas.maps.geometry import wrap_angle
from paas.maps.graph import build_lane_graph
from paas.maps.lanes import MapLane, sample_road
from paas.maps.model import DRIVABLE_LANE_TYPES, Header, LaneKey, OpenDrive, Road
from paas.maps.parser import parse_xodr
from paas.maps.signals import Crosswalk, MapSignal, place_crosswalks, place_signals

DEFAULT_STEP = 0.5


@dataclass(frozen=True)
class LaneMatch:
    """A pose projected onto a lane centreline.

    ``index``/``fraction``: the projection lies on the segment from sample
    ``index`` to ``index + 1`` at ``fraction``; ``distance``: arc length from
    the lane's entry; ``lateral``: signed offset (left of the driving
    direction positive); ``heading_error``: |pose yaw - lane heading| or None.
    """

    key: LaneKey
    index: int
    fraction: float
    distance: float
    x: float
    y: float
    heading: float
    lateral: float
    offset: float
    heading_error: float | None


class _LaneIndex:
    """KD-tree over the samples of a set of lanes, with per-point lane bookkeeping."""

    def __init__(self, lanes: list[MapLane]) -> None:
        self.lanes = lanes
        sizes = np.array([len(l.x) for l in lanes])
        self.owner = np.repeat(np.arange(len(lanes)), sizes)
        starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
        self.local = np.arange(int(sizes.sum())) - np.repeat(starts, sizes)
        self.tree = cKDTree(
            np.column_stack([np.concatenate([l.x for l in lanes]), np.concatenate([l.y for l in lanes])])
        )

    def candidates(self, x: float, y: float, k: int) -> list[LaneMatch]:
        """Best projection per lane among the lanes owning the k nearest samples.

        Each lane is projected onto the two segments around its nearest sample
        (exact for the densely sampled, smooth centrelines).
        """
        k = min(k, self.tree.n)
        _, idx = self.tree.query((x, y), k=k)
        nearest: dict[int, int] = {}
        for point in np.atleast_1d(idx):  # sorted by distance: first hit per lane is its nearest
            nearest.setdefault(int(self.owner[point]), int(self.local[point]))
        matches = []
        for li, pi in nearest.items():
            lane = self.lanes[li]
            segments = [i for i in (pi - 1, pi) if 0 <= i < len(lane.x) - 1]
            matches.append(min((_project(lane, i, x, y) for i in segments), key=lambda m: m.offset))
        return sorted(matches, key=lambda m: m.offset)


def _project(lane: MapLane, i: int, x: float, y: float) -> LaneMatch:
    ax, ay = lane.x[i], lane.y[i]
    dx, dy = lane.x[i + 1] - ax, lane.y[i + 1] - ay
    seg2 = dx * dx + dy * dy
    f = 0.0 if seg2 <= 0 else min(1.0, max(0.0, ((x - ax) * dx + (y - ay) * dy) / seg2))
    px, py = ax + f * dx, ay + f * dy
    h0, h1 = float(lane.heading[i]), float(lane.heading[i + 1])
    heading = wrap_angle(h0 + f * wrap_angle(h1 - h0))
    lateral = -math.sin(heading) * (x - px) + math.cos(heading) * (y - py)
    return LaneMatch(
        key=lane.key,
        index=i,
        fraction=f,
        distance=float(lane.distance[i] + f * (lane.distance[i + 1] - lane.distance[i])),
        x=float(px),
        y=float(py),
        heading=heading,
        lateral=float(lateral),
        offset=float(math.hypot(x - px, y - py)),
        heading_error=None,
    )


class RoadMap:
    """A parsed OpenDRIVE map with sampled lanes and the lane graph.

    ``lanes`` maps every non-centre lane to its :class:`MapLane`; ``graph``
    is the driving-direction lane graph (see :mod:`paas.maps.graph`) over
    drivable lane types; ``signals`` and ``crosswalks`` are placed in the
    map frame.
    """

    def __init__(
        self,
        odr: OpenDrive,
        *,
        step: float = DEFAULT_STEP,
        lane_change_cost: float | None = 20.0,
        respect_road_marks: bool = True,
    ) -> None:
        if step <= 0:
            raise ValueError("step must be positive")
        self.odr = odr
        self.step = step
        self.lanes: dict[LaneKey, MapLane] = {
            lane.key: lane for road in odr.roads.values() for lane in sample_road(road, step)
        }
        self.graph: nx.DiGraph = build_lane_graph(
            odr, self.lanes, lane_change_cost=lane_change_cost, respect_road_marks=respect_road_marks
        )
        self.signals: tuple[MapSignal, ...] = place_signals(odr, self.lanes)
        self.crosswalks: tuple[Crosswalk, ...] = place_crosswalks(odr)
        self._indexes: dict[frozenset[str], _LaneIndex] = {}

    @property
    def header(self) -> Header:
        """The file header (geoReference, lat_0/lon_0)."""
        return self.odr.header

    @property
    def name(self) -> str:
        """Source file name."""
        return self.odr.source

    def road(self, road_id: str) -> Road:
        """A road by id."""
        return self.odr.roads[road_id]

    def reference_pose(self, road_id: str, s: np.ndarray | float):
        """Vectorised reference-line (x, y, hdg, curvature) of a road at s."""
        return self.odr.roads[road_id].reference_line.evaluate(s)

    def lanes_of_type(self, types: frozenset[str] | set[str] | None = None) -> list[MapLane]:
        """Lanes whose type is in ``types`` (all non-centre lanes when None)."""
        return [l for l in self.lanes.values() if types is None or l.type in types]

    def centreline_km(self, types: frozenset[str] | set[str] | None = None) -> float:
        """Total centreline length in km of lanes of the given types (junction connectors included)."""
        return sum(l.length for l in self.lanes_of_type(types)) / 1000.0

    def signals_of_kind(self, kind: str) -> list[MapSignal]:
        """Signals whose :func:`~paas.maps.signals.signal_kind` is ``kind``."""
        return [s for s in self.signals if s.kind == kind]

    def _index(self, types: frozenset[str]) -> _LaneIndex:
        if types not in self._indexes:
            lanes = self.lanes_of_type(types)
            if not lanes:
                raise ValueError(f"the map has no lanes of types {sorted(types)}")
            self._indexes[types] = _LaneIndex(lanes)
        return self._indexes[types]

    def lanes_near(
        self,
        x: float,
        y: float,
        yaw: float | None = None,
        *,
        types: frozenset[str] = DRIVABLE_LANE_TYPES,
        max_heading_error: float = math.pi / 2,
        k: int = 64,
    ) -> list[LaneMatch]:
        """Projections of (x, y) onto nearby lanes, nearest first.

        With ``yaw`` given, lanes whose heading at the projection differs by
        more than ``max_heading_error`` are dropped.
        """
        index = self._index(frozenset(types))
        matches: list[LaneMatch] = []
        while True:
            matches = index.candidates(x, y, k)
            if yaw is not None:
                matches = [replace(m, heading_error=abs(wrap_angle(float(yaw) - m.heading))) for m in matches]
                matches = [m for m in matches if m.heading_error <= max_heading_error]
            if matches or k >= index.tree.n:
                return matches
            k *= 8

    def nearest_lane(
        self,
        x: float,
        y: float,
        yaw: float | None = None,
        *,
        types: frozenset[str] = DRIVABLE_LANE_TYPES,
        max_heading_error: float = math.pi / 2,
    ) -> LaneMatch | None:
        """The lane closest to (x, y); heading-aware when ``yaw`` is given.

        Returns None only when no lane passes the heading test.
        """
        matches = self.lanes_near(x, y, yaw, types=types, max_heading_error=max_heading_error)
        return matches[0] if matches else None


def load_map(path: str | Path, *, step: float = DEFAULT_STEP, **kwargs) -> RoadMap:
    """Parse an ``.xodr`` file and build its :class:`RoadMap` (see RoadMap for options)."""
    return RoadMap(parse_xodr(Path(path)), step=step, **kwargs)
