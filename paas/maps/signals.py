"""Signals and crosswalks placed in the map frame (ASAM OpenDRIVE 1.6, chapters 11 and 12).

A ``<signal>`` sits at road coordinates (s, t).  The lanes it controls come
from its ``<validity>`` records when they name real lanes; otherwise
from its ``orientation`` ("+" = traffic along +s, "-" = against s, "none" =
both) applied to the drivable lanes of the lane section at s.
``<signalReference>`` elements re-use a signal for lanes of another
road; CARLA/RoadRunner maps put the real controlled lanes (the junction
connecting lanes) there and give the signal itself ``validity 0..0`` with an
orientation whose sense is inverted relative to the standard, so when a
signal has references, :attr:`MapSignal.controlled_lanes` are the
references' lanes only.

Signal types follow the ``country="OpenDRIVE"`` catalogue CARLA uses:
``1000001`` traffic light, ``206`` stop sign, ``205`` yield sign.
Crosswalks are ``<object type="crosswalk">`` with ``<outline>`` corners.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from paas.maps.lanes import MapLane
from paas.maps.model import DRIVABLE_LANE_TYPES, LaneKey, OpenDrive, Road, RoadObject, Validity

SIGNAL_KINDS = {"1000001": "traffic_light", "206": "stop", "205": "yield", "274": "speed_limit"}


def signal_kind(signal_type: str) -> str:
    """traffic_light / stop / yield / speed_limit for known ``@type`` codes, else "other"."""
    return SIGNAL_KINDS.get(signal_type, "other")


@dataclass(frozen=True)
class SignalPlacement:
    """Where a signal or one of its references applies: road, (s, t) and lanes."""

    road: str
    s: float
    t: float
    orientation: str
    lanes: tuple[LaneKey, ...]


@dataclass(frozen=True)
class MapSignal:
    """A signal with its map pose and controlled lanes.

    ``heading`` is the reference-line heading at s, turned by pi for
    orientation "-", plus ``hOffset``: the travel direction it addresses.
    """

    id: str
    name: str
    kind: str
    type: str
    subtype: str
    dynamic: bool
    value: float | None
    x: float
    y: float
    heading: float
    placement: SignalPlacement
    references: tuple[SignalPlacement, ...]

    @property
    def road(self) -> str:
        """Road the signal is placed on."""
        return self.placement.road

    @property
    def controlled_lanes(self) -> tuple[LaneKey, ...]:
        """Lanes whose traffic the signal regulates (references first, see module doc)."""
        if self.references:
            return tuple(dict.fromkeys(k for r in self.references for k in r.lanes))
        return self.placement.lanes


@dataclass(frozen=True, eq=False)
class Crosswalk:
    """A crosswalk object: closed outline polygon (N, 2) in the map frame."""

    id: str
    name: str
    road: str
    s: float
    t: float
    polygon: np.ndarray

    @property
    def centroid(self) -> tuple[float, float]:
        """Mean of the outline vertices."""
        c = self.polygon.mean(axis=0)
        return float(c[0]), float(c[1])


def _controlled(
    road: Road,
    s: float,
    orientation: str,
    validities: tuple[Validity, ...],
    lanes: Mapping[LaneKey, MapLane],
) -> tuple[LaneKey, ...]:
    section = road.sections[road.section_index_at(s)]
    candidates = [
        LaneKey(road.id, section.index, lane.id)
        for lane in section.lanes
        if lane.id != 0 and lane.type in DRIVABLE_LANE_TYPES
    ]
    ranges = [(min(v.from_lane, v.to_lane), max(v.from_lane, v.to_lane)) for v in validities]
    ranges = [r for r in ranges if r != (0, 0)]
    if ranges:
        return tuple(k for k in candidates if any(lo <= k.lane <= hi for lo, hi in ranges))
    return tuple(
        k
        for k in candidates
        if k in lanes and (orientation == "none" or lanes[k].bidirectional or lanes[k].forward == (orientation == "+"))
    )


def place_signals(odr: OpenDrive, lanes: Mapping[LaneKey, MapLane]) -> tuple[MapSignal, ...]:
    """All signals of the map with poses, controlled lanes and references."""
    references: dict[str, list[SignalPlacement]] = {}
    for road in odr.roads.values():
        for ref in road.signal_references:
            lanes_ref = _controlled(road, ref.s, ref.orientation, ref.validities, lanes)
            references.setdefault(ref.id, []).append(SignalPlacement(road.id, ref.s, ref.t, ref.orientation, lanes_ref))
    placed = []
    for road in odr.roads.values():
        for sig in road.signals:
            x, y, hdg = road.reference_line.pose_at(sig.s)
            heading = hdg + (math.pi if sig.orientation == "-" else 0.0) + sig.h_offset
            own = _controlled(road, sig.s, sig.orientation, sig.validities, lanes)
            placed.append(
                MapSignal(
                    id=sig.id,
                    name=sig.name,
                    kind=signal_kind(sig.type),
                    type=sig.type,
                    subtype=sig.subtype,
                    dynamic=sig.dynamic,
                    value=sig.value,
                    x=x - math.sin(hdg) * sig.t,
                    y=y + math.cos(hdg) * sig.t,
                    heading=math.atan2(math.sin(heading), math.cos(heading)),
                    placement=SignalPlacement(road.id, sig.s, sig.t, sig.orientation, own),
                    references=tuple(references.get(sig.id, ())),
                )
            )
    return tuple(placed)


def object_polygon(road: Road, obj: RoadObject) -> np.ndarray:
    """Outline of a road object in the map frame, closed (first vertex repeated).

    ``cornerLocal`` (u, v) are rotated by road heading + object ``hdg`` about
    the object origin; ``cornerRoad`` (s, t) are placed on the road directly;
    without an outline, the length x width rectangle is used.
    """
    if obj.outline_road:
        st = np.array(obj.outline_road)
        ref = road.reference_line.evaluate(st[:, 0])
        pts = np.column_stack((ref.x - np.sin(ref.hdg) * st[:, 1], ref.y + np.cos(ref.hdg) * st[:, 1]))
    else:
        x, y, hdg = road.reference_line.pose_at(obj.s)
        ox, oy = x - math.sin(hdg) * obj.t, y + math.cos(hdg) * obj.t
        if obj.outline_local:
            uv = np.array(obj.outline_local)
        else:
            hl, hw = obj.length / 2.0, obj.width / 2.0
            uv = np.array([(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)])
        yaw = hdg + obj.hdg
        c, s = math.cos(yaw), math.sin(yaw)
        pts = np.column_stack((ox + c * uv[:, 0] - s * uv[:, 1], oy + s * uv[:, 0] + c * uv[:, 1]))
    if len(pts) and not np.allclose(pts[0], pts[-1]):
        pts = np.vstack((pts, pts[:1]))
    return pts


def place_crosswalks(odr: OpenDrive) -> tuple[Crosswalk, ...]:
    """Every ``<object type="crosswalk">`` with its outline polygon."""
    return tuple(
        Crosswalk(obj.id, obj.name, road.id, obj.s, obj.t, object_polygon(road, obj))
        for road in odr.roads.values()
        for obj in road.objects
        if obj.type == "crosswalk"
    )
