"""Directed lane graph in the driving direction (ASAM OpenDRIVE 1.6, chapters 8-10).

Nodes are :class:`LaneKey` (road id, lane-section index, lane id) of the
selected lane types.  Topology is collected first as undirected *endpoint
links* ``(lane A, end of A) <-> (lane B, end of B)`` from three sources:

* lane ``<link>`` predecessor/successor ids between sections of one road;
* the same ids across roads, at the section named by the road link's
  ``contactPoint`` (road ``<link>``, lane ``<link>``);
* junction ``<connection>``/``<laneLink>`` from an incoming road's lane to a
  connecting road's lane at ``contactPoint`` (junction ``<connection>``).

An endpoint link becomes the edge A -> B when A is left at its end and B is
entered at its end: a lane driven along +s is entered at "start" and left at
"end" (see :func:`paas.maps.lanes.drives_forward`).  This single rule covers
every contact-point combination.

Edges carry ``kind`` ("follow" or "lane_change") and ``weight``: a follow
edge costs the length of the lane entered; a lane change to the adjacent
same-direction lane of the same section costs ``lane_change_cost`` metres,
more on short lanes (the parallel lane's length is already paid).  Lane changes honour the
``roadMark@laneChange`` of the shared border when ``respect_road_marks``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import networkx as nx
import numpy as np

from paas.maps.lanes import MapLane
from paas.maps.model import DRIVABLE_LANE_TYPES, LaneKey, LaneSection, OpenDrive, Road

Endpoint = tuple[LaneKey, str]


def _section_at(road: Road, contact: str) -> int:
    return 0 if contact == "start" else len(road.sections) - 1


def _junction_end(incoming: Road, junction_id: str, connecting: Road, contact: str) -> str:
    """Which end ("start"/"end") of ``incoming`` meets the junction's connecting road."""
    ends = [
        end
        for end, link in (("start", incoming.predecessor), ("end", incoming.successor))
        if link is not None
        and (link.element_id, link.element_type) in ((junction_id, "junction"), (connecting.id, "road"))
    ]
    if len(ends) == 1:
        return ends[0]
    # Both or neither end names the junction: pick the geometrically closer end.
    target = connecting.reference_line.pose_at(0.0 if contact == "start" else connecting.length)
    gaps = {}
    for end in ("start", "end"):
        x, y, _ = incoming.reference_line.pose_at(0.0 if end == "start" else incoming.length)
        gaps[end] = np.hypot(x - target[0], y - target[1])
    return min(gaps, key=gaps.get)


def endpoint_links(odr: OpenDrive) -> Iterator[tuple[Endpoint, Endpoint]]:
    """All lane endpoint links of the map (may name lanes that do not exist)."""
    for road in odr.roads.values():
        last = len(road.sections) - 1
        for section in road.sections:
            for lane in section.lanes:
                if lane.id == 0:
                    continue
                key = LaneKey(road.id, section.index, lane.id)
                for succ in lane.successors:
                    if section.index < last:
                        yield (key, "end"), (LaneKey(road.id, section.index + 1, succ), "start")
                    elif road.successor is not None and road.successor.element_type == "road":
                        other = odr.roads[road.successor.element_id]
                        cp = road.successor.contact_point
                        yield (key, "end"), (LaneKey(other.id, _section_at(other, cp), succ), cp)
                for pred in lane.predecessors:
                    if section.index > 0:
                        yield (key, "start"), (LaneKey(road.id, section.index - 1, pred), "end")
                    elif road.predecessor is not None and road.predecessor.element_type == "road":
                        other = odr.roads[road.predecessor.element_id]
                        cp = road.predecessor.contact_point
                        yield (key, "start"), (LaneKey(other.id, _section_at(other, cp), pred), cp)
    for junction in odr.junctions.values():
        for conn in junction.connections:
            incoming = odr.roads[conn.incoming_road]
            connecting = odr.roads[conn.connecting_road]
            end = _junction_end(incoming, junction.id, connecting, conn.contact_point)
            for link in conn.lane_links:
                yield (
                    (LaneKey(incoming.id, _section_at(incoming, end), link.from_lane), end),
                    (
                        LaneKey(connecting.id, _section_at(connecting, conn.contact_point), link.to_lane),
                        conn.contact_point,
                    ),
                )


def _exits(lane: MapLane) -> tuple[str, ...]:
    if lane.bidirectional:
        return ("start", "end")
    return ("end",) if lane.forward else ("start",)


def _entries(lane: MapLane) -> tuple[str, ...]:
    if lane.bidirectional:
        return ("start", "end")
    return ("start",) if lane.forward else ("end",)


def _endpoint_xy(lane: MapLane, end: str) -> np.ndarray:
    i = 0 if (end == "start") == lane.forward else -1
    return np.array([lane.x[i], lane.y[i]])


def _lane_change_allowed(section: LaneSection, src: int, dst: int) -> bool:
    """roadMark@laneChange of the border shared by lanes src and dst (``<roadMark>``).

    The border is the outer border of the inner lane; moving to a higher id
    needs "increase" or "both", to a lower id "decrease" or "both".
    """
    inner = section.lane(src if abs(src) < abs(dst) else dst)
    if inner is None or not inner.road_marks:
        return True
    wanted = "increase" if dst > src else "decrease"
    return any(m.lane_change in (wanted, "both") for m in inner.road_marks)


def build_lane_graph(
    odr: OpenDrive,
    lanes: Mapping[LaneKey, MapLane],
    *,
    types: frozenset[str] = DRIVABLE_LANE_TYPES,
    lane_change_cost: float | None = 20.0,
    min_lane_change_length: float = 15.0,
    lane_change_room: float = 30.0,
    respect_road_marks: bool = True,
) -> nx.DiGraph:
    """The directed lane graph over lanes whose type is in ``types``.

    ``lane_change_cost=None`` disables lane-change edges; lanes shorter than
    ``min_lane_change_length`` get none, and on lanes shorter than
    ``lane_change_room`` the cost grows with (room / length)^2 so that routes
    change lanes where there is space.  Each follow edge
    records ``gap``: the distance between the exit and entry points, a
    consistency check on the map's links.  Links naming missing lanes are
    listed in ``graph.graph["dangling"]``.
    """
    graph = nx.DiGraph()
    for key, lane in lanes.items():
        if lane.type in types:
            graph.add_node(key, length=lane.length, type=lane.type, junction=lane.junction)
    dangling: list[tuple[Endpoint, Endpoint]] = []
    for (a, ea), (b, eb) in endpoint_links(odr):
        if a not in lanes or b not in lanes:
            dangling.append(((a, ea), (b, eb)))
            continue
        if a not in graph or b not in graph:
            continue
        la, lb = lanes[a], lanes[b]
        for (src, es, ls), (dst, ed, ld) in (((a, ea, la), (b, eb, lb)), ((b, eb, lb), (a, ea, la))):
            if es in _exits(ls) and ed in _entries(ld):
                gap = float(np.linalg.norm(_endpoint_xy(ls, es) - _endpoint_xy(ld, ed)))
                graph.add_edge(src, dst, kind="follow", weight=ld.length, gap=gap)
    if lane_change_cost is not None:
        for road in odr.roads.values():
            if road.in_junction:
                continue
            for section in road.sections:
                for lane in section.lanes:
                    src = LaneKey(road.id, section.index, lane.id)
                    if src not in graph or lanes[src].length < min_lane_change_length:
                        continue
                    for dst_id in (lane.id - 1, lane.id + 1):
                        dst = LaneKey(road.id, section.index, dst_id)
                        if dst_id == 0 or dst not in graph or lanes[dst].forward != lanes[src].forward:
                            continue
                        if lanes[dst].length < min_lane_change_length:
                            continue
                        if respect_road_marks and not _lane_change_allowed(section, lane.id, dst_id):
                            continue
                        if not graph.has_edge(src, dst):
                            cramped = max(1.0, lane_change_room / lanes[src].length) ** 2
                            weight = lane_change_cost * cramped
                            graph.add_edge(src, dst, kind="lane_change", weight=weight, gap=0.0)
    graph.graph["dangling"] = dangling
    return graph
