"""Immutable records of the parsed OpenDRIVE content (ASAM OpenDRIVE 1.4-1.6).

These mirror the XML closely and hold no derived geometry; sampled lanes,
the lane graph and placed signals live in :mod:`paas.maps.roadmap`.
Identifiers stay strings as in the standard (``road@id`` is a string).
All lengths are metres, angles radians, speeds m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

from paas.maps.geometry import ReferenceLine

# Lane types a vehicle may drive on (e_laneType, chapter 9).
DRIVABLE_LANE_TYPES = frozenset({"driving", "entry", "exit", "onRamp", "offRamp", "connectingRamp", "bidirectional"})


class LaneKey(NamedTuple):
    """Identity of a lane: road id, lane-section index within the road, lane id.

    On the wire a lane is named 'road:section:lane' (`name`, `parse`).
    """

    road: str
    section: int
    lane: int

    @property
    def name(self) -> str:
        """The wire name 'road:section:lane'."""
        return f"{self.road}:{self.section}:{self.lane}"

    @staticmethod
    def parse(text: str) -> LaneKey | None:
        """LaneKey of 'road:section:lane' (road ids may contain ':'), None when malformed."""
        parts = text.rsplit(":", 2)
        if len(parts) != 3:
            return None
        try:
            return LaneKey(parts[0], int(parts[1]), int(parts[2]))
        except ValueError:
            return None


@dataclass(frozen=True)
class CubicRecord:
    """A cubic a + b ds + c ds^2 + d ds^3 valid from ``s`` (laneOffset, width, border).

    ``s`` is road s for laneOffset and the sOffset within the lane section
    for lane width/border records.
    """

    s: float
    a: float
    b: float
    c: float
    d: float


@dataclass(frozen=True)
class SpeedRecord:
    """Speed limit from ``s`` on (road ``<type><speed>``; lane ``<speed>``).

    ``max_mps`` is None for "no limit"/"undefined".  For lane records ``s``
    is the sOffset within the section.
    """

    s: float
    max_mps: float | None


@dataclass(frozen=True)
class RoadMark:
    """Road marking on a lane's outer border (``<roadMark>``); ``lane_change`` is none/increase/decrease/both."""

    s_offset: float
    type: str
    color: str
    lane_change: str


@dataclass(frozen=True)
class Lane:
    """One ``<lane>`` of a lane section.

    ``predecessors``/``successors`` are lane ids in the neighbouring section
    or road (1.4 allows one of each, later versions several).  ``direction``
    is the 1.7 ``@direction`` attribute when present.
    """

    id: int
    type: str
    level: bool
    predecessors: tuple[int, ...]
    successors: tuple[int, ...]
    widths: tuple[CubicRecord, ...]
    borders: tuple[CubicRecord, ...]
    road_marks: tuple[RoadMark, ...]
    speeds: tuple[SpeedRecord, ...]
    direction: str | None = None
    line: int = 0


@dataclass(frozen=True)
class LaneSection:
    """Lanes valid over [s, s_end) of a road (``<laneSection>``); ``lanes`` ordered left (max id) to right."""

    index: int
    s: float
    s_end: float
    single_side: bool
    lanes: tuple[Lane, ...]
    line: int = 0
    _by_id: dict[int, Lane] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_id", {lane.id: lane for lane in self.lanes})

    def lane(self, lane_id: int) -> Lane | None:
        """The lane with this id, or None."""
        return self._by_id.get(lane_id)

    @property
    def length(self) -> float:
        """Section length along the reference line."""
        return self.s_end - self.s


@dataclass(frozen=True)
class RoadLink:
    """Road ``<predecessor>``/``<successor>``: a road (with contact point) or a junction."""

    element_type: str
    element_id: str
    contact_point: str | None
    line: int = 0


@dataclass(frozen=True)
class Validity:
    """Lanes a signal or object applies to: ids ``from_lane`` .. ``to_lane`` (``<validity>``)."""

    from_lane: int
    to_lane: int


@dataclass(frozen=True)
class Signal:
    """A ``<signal>`` (chapter 12): traffic light, sign, ... placed at road (s, t)."""

    id: str
    name: str
    s: float
    t: float
    type: str
    subtype: str
    country: str
    dynamic: bool
    orientation: str
    value: float | None
    unit: str | None
    z_offset: float
    h_offset: float
    validities: tuple[Validity, ...]
    line: int = 0


@dataclass(frozen=True)
class SignalReference:
    """A ``<signalReference>``: re-uses signal ``id`` for lanes of another road."""

    id: str
    s: float
    t: float
    orientation: str
    validities: tuple[Validity, ...]
    line: int = 0


@dataclass(frozen=True)
class RoadObject:
    """A road ``<object>`` (chapter 11) such as a crosswalk, with its outline.

    ``outline_local`` holds ``<cornerLocal>`` (u, v) points relative to the
    object pose; ``outline_road`` holds ``<cornerRoad>`` (s, t) points.
    """

    id: str
    name: str
    type: str
    s: float
    t: float
    z_offset: float
    hdg: float
    orientation: str
    length: float
    width: float
    outline_local: tuple[tuple[float, float], ...]
    outline_road: tuple[tuple[float, float], ...]
    line: int = 0


@dataclass(frozen=True)
class Road:
    """A ``<road>`` (chapter 8). ``junction`` is "-1" for roads outside junctions.

    ``rule`` is the traffic rule (``@rule``, "RHT" when absent).
    """

    id: str
    name: str
    length: float
    junction: str
    rule: str
    predecessor: RoadLink | None
    successor: RoadLink | None
    reference_line: ReferenceLine
    lane_offsets: tuple[CubicRecord, ...]
    sections: tuple[LaneSection, ...]
    speeds: tuple[SpeedRecord, ...]
    signals: tuple[Signal, ...]
    signal_references: tuple[SignalReference, ...]
    objects: tuple[RoadObject, ...]
    line: int = 0

    @property
    def in_junction(self) -> bool:
        """True for connecting roads inside a junction."""
        return self.junction != "-1"

    def section_index_at(self, s: float) -> int:
        """Index of the lane section containing road coordinate s."""
        index = 0
        for section in self.sections:
            if section.s <= s:
                index = section.index
        return index


@dataclass(frozen=True)
class LaneLink:
    """Junction lane link: lane ``from_lane`` of the incoming road to ``to_lane`` of the connecting road."""

    from_lane: int
    to_lane: int


@dataclass(frozen=True)
class Connection:
    """Junction ``<connection>``; ``contact_point`` is on the connecting road."""

    id: str
    incoming_road: str
    connecting_road: str
    contact_point: str
    lane_links: tuple[LaneLink, ...]
    line: int = 0


@dataclass(frozen=True)
class Junction:
    """A ``<junction>`` (chapter 10) with its connections and controller ids."""

    id: str
    name: str
    connections: tuple[Connection, ...]
    controllers: tuple[str, ...]
    line: int = 0


@dataclass(frozen=True)
class Controller:
    """A signal ``<controller>`` grouping signals switched together."""

    id: str
    name: str
    sequence: int | None
    signal_ids: tuple[str, ...]


@dataclass(frozen=True)
class Header:
    """The ``<header>``. ``lat_0``/``lon_0`` come from the PROJ string
    of ``<geoReference>`` (None when absent) and anchor the map frame for GNSS.
    """

    rev_major: int
    rev_minor: int
    name: str
    vendor: str
    date: str
    north: float
    south: float
    east: float
    west: float
    geo_reference: str
    proj_params: tuple[tuple[str, str], ...]
    lat_0: float | None
    lon_0: float | None


@dataclass(frozen=True)
class OpenDrive:
    """A parsed ``.xodr`` file."""

    header: Header
    roads: dict[str, Road]
    junctions: dict[str, Junction]
    controllers: dict[str, Controller]
    source: str = "<string>"
