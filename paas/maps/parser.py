"""OpenDRIVE XML to :mod:`paas.maps.model` records.

Reads the elements the stack needs (ASAM OpenDRIVE 1.4-1.6): header and
geoReference, road links and types with speed limits (chapter 8), planView
geometry (chapter 7), laneOffset and lane sections with lane links, widths,
borders, road marks and speeds (chapter 9), junctions (chapter 10), objects
with outlines (chapter 11), signals and signal references (chapter 12).  Elevation,
superelevation and lateral shape are ignored: the map is used in 2-D.

Every malformed input raises :class:`MapError` naming the element and line.
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path

from paas.maps.errors import MapError
from paas.maps.geometry import Arc, Geometry, Line, ParamPoly3, Poly3, ReferenceLine, Spiral
from paas.maps.model import (
    Connection,
    Controller,
    CubicRecord,
    Header,
    Junction,
    Lane,
    LaneLink,
    LaneSection,
    OpenDrive,
    Road,
    RoadLink,
    RoadMark,
    RoadObject,
    Signal,
    SignalReference,
    SpeedRecord,
    Validity,
)
from paas.maps.xmltree import XmlNode, parse_xml

# e_unitSpeed: conversion of speed units to m/s.
_SPEED_UNITS = {
    "m/s": 1.0,
    "mps": 1.0,
    "km/h": 1.0 / 3.6,
    "kmh": 1.0 / 3.6,
    "kph": 1.0 / 3.6,
    "mph": 0.44704,
}
_NO_LIMIT = {"no limit", "undefined", "none", ""}
_PROJ_PARAM = re.compile(r"\+([A-Za-z_0-9]+)(?:=(\S+))?")


def parse_xodr(source: str | Path | bytes) -> OpenDrive:
    """Parse an OpenDRIVE file (path) or document (bytes / XML text)."""
    if isinstance(source, Path) or (isinstance(source, str) and not source.lstrip().startswith("<")):
        path = Path(source)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise MapError(f"cannot read map file: {exc.strerror}", source=str(path)) from None
        name = path.name
    else:
        data, name = source, "<string>"
    root = parse_xml(data, name)
    if root.tag != "OpenDRIVE":
        raise root.error("root element must be <OpenDRIVE>")
    header_node = root.find("header")
    if header_node is None:
        raise root.error("missing <header>")
    roads: dict[str, Road] = {}
    for node in root.findall("road"):
        road = _road(node)
        if road.id in roads:
            raise node.error(f"duplicate road id {road.id!r}")
        roads[road.id] = road
    junctions = {j.id: j for j in (_junction(node) for node in root.findall("junction"))}
    controllers = {c.id: c for c in (_controller(node) for node in root.findall("controller"))}
    _check_references(root, roads, junctions)
    return OpenDrive(_header(header_node), roads, junctions, controllers, name)


def speed_to_mps(value: str, unit: str | None, node: XmlNode) -> float | None:
    """Convert an OpenDRIVE speed (``max`` + ``unit``, default m/s) to m/s; None means no limit."""
    if value.strip().lower() in _NO_LIMIT:
        return None
    factor = _SPEED_UNITS.get((unit or "m/s").strip().lower())
    if factor is None:
        raise node.error(f"unknown speed unit {unit!r}")
    try:
        return float(value) * factor
    except ValueError:
        raise node.error(f"speed max={value!r} is not a number") from None


def _header(node: XmlNode) -> Header:
    geo = node.find("geoReference")
    geo_text = geo.text.strip() if geo is not None else ""
    params = tuple((m.group(1), m.group(2) or "") for m in _PROJ_PARAM.finditer(geo_text))
    lookup = dict(params)

    def proj_float(key: str) -> float | None:
        try:
            return float(lookup[key]) if key in lookup else None
        except ValueError:
            raise geo.error(f"+{key}={lookup[key]!r} is not a number") from None

    return Header(
        rev_major=int(node.opt_float("revMajor", 1)),
        rev_minor=int(node.opt_float("revMinor", 4)),
        name=node.opt_attr("name", ""),
        vendor=node.opt_attr("vendor", ""),
        date=node.opt_attr("date", ""),
        north=node.opt_float("north", 0.0),
        south=node.opt_float("south", 0.0),
        east=node.opt_float("east", 0.0),
        west=node.opt_float("west", 0.0),
        geo_reference=geo_text,
        proj_params=params,
        lat_0=proj_float("lat_0"),
        lon_0=proj_float("lon_0"),
    )


def _road(node: XmlNode) -> Road:
    road_id = node.req_attr("id")
    length = node.req_float("length")
    plan_view = node.find("planView")
    if plan_view is None:
        raise node.error(f"road {road_id!r} has no <planView>")
    geometries = tuple(_geometry(g) for g in plan_view.findall("geometry"))
    if not geometries:
        raise plan_view.error(f"road {road_id!r} has no <geometry>")
    lanes = node.find("lanes")
    if lanes is None:
        raise node.error(f"road {road_id!r} has no <lanes>")
    link = node.find("link")
    predecessor = successor = None
    if link is not None:
        predecessor = _road_link(link.find("predecessor"))
        successor = _road_link(link.find("successor"))
    signals_node = node.find("signals")
    objects_node = node.find("objects")
    rule = (node.opt_attr("rule", "RHT") or "RHT").upper()
    if rule not in ("RHT", "LHT"):
        raise node.error(f"unknown traffic rule {rule!r}")
    return Road(
        id=road_id,
        name=node.opt_attr("name", ""),
        length=length,
        junction=node.opt_attr("junction", "-1") or "-1",
        rule=rule,
        predecessor=predecessor,
        successor=successor,
        reference_line=ReferenceLine(geometries),
        lane_offsets=tuple(_cubic(n, "s") for n in lanes.findall("laneOffset")),
        sections=_sections(lanes, length),
        speeds=tuple(_road_speeds(node)),
        signals=tuple(_signal(n) for n in signals_node.findall("signal")) if signals_node is not None else (),
        signal_references=(
            tuple(_signal_reference(n) for n in signals_node.findall("signalReference"))
            if signals_node is not None
            else ()
        ),
        objects=tuple(_object(n) for n in objects_node.findall("object")) if objects_node is not None else (),
        line=node.line,
    )


def _geometry(node: XmlNode) -> Geometry:
    base = (
        node.req_float("s"),
        node.req_float("x"),
        node.req_float("y"),
        node.req_float("hdg"),
        node.req_float("length"),
    )
    if base[4] < 0:
        raise node.error("negative geometry length")
    kinds = [child for child in node.children if child.tag != "userData"]
    if len(kinds) != 1:
        raise node.error(f"expected exactly one geometry primitive, found {[k.tag for k in kinds]}")
    kind = kinds[0]
    if kind.tag == "line":
        return Line(*base)
    if kind.tag == "arc":
        return Arc(*base, kind.req_float("curvature"))
    if kind.tag == "spiral":
        return Spiral(*base, kind.req_float("curvStart"), kind.req_float("curvEnd"))
    if kind.tag == "poly3":
        return Poly3(*base, *(kind.req_float(k) for k in "abcd"))
    if kind.tag == "paramPoly3":
        p_range = kind.opt_attr("pRange", "normalized")
        if p_range not in ("normalized", "arcLength"):
            raise kind.error(f"unknown pRange {p_range!r}")
        coeffs = [kind.req_float(f"{k}{axis}") for axis in "UV" for k in "abcd"]
        return ParamPoly3(*base, *coeffs, p_range=p_range)
    raise kind.error("unknown geometry type")


def _road_link(node: XmlNode | None) -> RoadLink | None:
    if node is None:
        return None
    element_type = node.req_attr("elementType")
    if element_type not in ("road", "junction"):
        raise node.error(f"unknown elementType {element_type!r}")
    contact = node.opt_attr("contactPoint")
    if element_type == "road" and contact not in ("start", "end"):
        raise node.error("a road link needs contactPoint 'start' or 'end'")
    return RoadLink(element_type, node.req_attr("elementId"), contact, node.line)


def _road_speeds(road: XmlNode) -> list[SpeedRecord]:
    records = []
    for type_node in road.findall("type"):
        speed = type_node.find("speed")
        max_mps = speed_to_mps(speed.req_attr("max"), speed.opt_attr("unit"), speed) if speed is not None else None
        records.append(SpeedRecord(type_node.req_float("s"), max_mps))
    return sorted(records, key=lambda r: r.s)


def _cubic(node: XmlNode, s_attr: str) -> CubicRecord:
    return CubicRecord(node.req_float(s_attr), *(node.req_float(k) for k in "abcd"))


def _sections(lanes: XmlNode, road_length: float) -> tuple[LaneSection, ...]:
    nodes = lanes.findall("laneSection")
    if not nodes:
        raise lanes.error("no <laneSection>")
    starts = [n.req_float("s") for n in nodes]
    if any(b < a for a, b in itertools.pairwise(starts)):
        raise lanes.error("lane sections are not in ascending s order")
    sections = []
    for index, (node, s) in enumerate(zip(nodes, starts, strict=True)):
        s_end = starts[index + 1] if index + 1 < len(nodes) else road_length
        lane_list: list[Lane] = []
        for side, sign in (("left", 1), ("center", 0), ("right", -1)):
            group = node.find(side)
            if group is None:
                continue
            for lane_node in group.findall("lane"):
                lane = _lane(lane_node)
                if (lane.id > 0) - (lane.id < 0) != sign:
                    raise lane_node.error(f"lane id {lane.id} does not belong in <{side}>")
                lane_list.append(lane)
        lane_list.sort(key=lambda lane: -lane.id)
        ids = [lane.id for lane in lane_list]
        if len(set(ids)) != len(ids):
            raise node.error(f"duplicate lane ids {ids}")
        single_side = (node.opt_attr("singleSide", "false") or "false").lower() == "true"
        sections.append(LaneSection(index, s, max(s_end, s), single_side, tuple(lane_list), node.line))
    return tuple(sections)


def _lane(node: XmlNode) -> Lane:
    link = node.find("link")
    preds: tuple[int, ...] = ()
    succs: tuple[int, ...] = ()
    if link is not None:
        preds = tuple(p.req_int("id") for p in link.findall("predecessor"))
        succs = tuple(p.req_int("id") for p in link.findall("successor"))
    lane_id = node.req_int("id")
    widths = tuple(sorted((_cubic(n, "sOffset") for n in node.findall("width")), key=lambda r: r.s))
    borders = tuple(sorted((_cubic(n, "sOffset") for n in node.findall("border")), key=lambda r: r.s))
    marks = tuple(
        RoadMark(
            m.opt_float("sOffset", 0.0),
            m.opt_attr("type", "none"),
            m.opt_attr("color", "standard"),
            m.opt_attr("laneChange", "both") or "both",
        )
        for m in node.findall("roadMark")
    )
    speeds = tuple(
        SpeedRecord(n.opt_float("sOffset", 0.0), speed_to_mps(n.req_attr("max"), n.opt_attr("unit"), n))
        for n in node.findall("speed")
    )
    return Lane(
        id=lane_id,
        type=node.opt_attr("type", "none") or "none",
        level=(node.opt_attr("level", "false") or "false").lower() in ("true", "1"),
        predecessors=preds,
        successors=succs,
        widths=widths,
        borders=borders,
        road_marks=marks,
        speeds=speeds,
        direction=node.opt_attr("direction"),
        line=node.line,
    )


def _validities(node: XmlNode) -> tuple[Validity, ...]:
    return tuple(Validity(v.req_int("fromLane"), v.req_int("toLane")) for v in node.findall("validity"))


def _orientation(node: XmlNode) -> str:
    orientation = node.opt_attr("orientation", "none") or "none"
    if orientation not in ("+", "-", "none"):
        raise node.error(f"unknown orientation {orientation!r}")
    return orientation


def _signal(node: XmlNode) -> Signal:
    value = node.opt_float("value", None)
    return Signal(
        id=node.req_attr("id"),
        name=node.opt_attr("name", ""),
        s=node.req_float("s"),
        t=node.req_float("t"),
        type=node.opt_attr("type", "-1"),
        subtype=node.opt_attr("subtype", "-1"),
        country=node.opt_attr("country", ""),
        dynamic=(node.opt_attr("dynamic", "no") or "no").lower() == "yes",
        orientation=_orientation(node),
        value=value,
        unit=node.opt_attr("unit"),
        z_offset=node.opt_float("zOffset", 0.0),
        h_offset=node.opt_float("hOffset", 0.0),
        validities=_validities(node),
        line=node.line,
    )


def _signal_reference(node: XmlNode) -> SignalReference:
    return SignalReference(
        id=node.req_attr("id"),
        s=node.req_float("s"),
        t=node.req_float("t"),
        orientation=_orientation(node),
        validities=_validities(node),
        line=node.line,
    )


def _object(node: XmlNode) -> RoadObject:
    outlines = node.findall("outline")
    wrapper = node.find("outlines")
    if wrapper is not None:
        outlines += wrapper.findall("outline")
    local: list[tuple[float, float]] = []
    road: list[tuple[float, float]] = []
    if outlines:
        first = outlines[0]
        local = [(c.req_float("u"), c.req_float("v")) for c in first.findall("cornerLocal")]
        road = [(c.req_float("s"), c.req_float("t")) for c in first.findall("cornerRoad")]
    return RoadObject(
        id=node.req_attr("id"),
        name=node.opt_attr("name", ""),
        type=node.opt_attr("type", "none"),
        s=node.req_float("s"),
        t=node.req_float("t"),
        z_offset=node.opt_float("zOffset", 0.0),
        hdg=node.opt_float("hdg", 0.0),
        orientation=node.opt_attr("orientation", "none") or "none",
        length=node.opt_float("length", 0.0),
        width=node.opt_float("width", 0.0),
        outline_local=tuple(local),
        outline_road=tuple(road),
        line=node.line,
    )


def _junction(node: XmlNode) -> Junction:
    connections = []
    for conn in node.findall("connection"):
        contact = conn.req_attr("contactPoint")
        if contact not in ("start", "end"):
            raise conn.error(f"contactPoint must be 'start' or 'end', not {contact!r}")
        links = tuple(LaneLink(l.req_int("from"), l.req_int("to")) for l in conn.findall("laneLink"))
        connections.append(
            Connection(
                id=conn.req_attr("id"),
                incoming_road=conn.req_attr("incomingRoad"),
                connecting_road=conn.req_attr("connectingRoad"),
                contact_point=contact,
                lane_links=links,
                line=conn.line,
            )
        )
    controllers = tuple(c.req_attr("id") for c in node.findall("controller"))
    name = node.opt_attr("name", "")
    return Junction(node.req_attr("id"), name, tuple(connections), controllers, node.line)


def _controller(node: XmlNode) -> Controller:
    sequence = node.opt_float("sequence", None)
    signal_ids = tuple(dict.fromkeys(c.req_attr("signalId") for c in node.findall("control")))
    return Controller(
        node.req_attr("id"),
        node.opt_attr("name", ""),
        None if sequence is None else int(sequence),
        signal_ids,
    )


def _check_references(root: XmlNode, roads: dict[str, Road], junctions: dict[str, Junction]) -> None:
    """Links must point at roads/junctions that exist (dangling links break the lane graph)."""
    for road in roads.values():
        for link in (road.predecessor, road.successor):
            if link is None:
                continue
            table = roads if link.element_type == "road" else junctions
            if link.element_id not in table:
                raise MapError(
                    f"road {road.id!r} links to unknown {link.element_type} {link.element_id!r}",
                    element="predecessor" if link is road.predecessor else "successor",
                    line=link.line,
                    source=root.source,
                )
    for junction in junctions.values():
        for conn in junction.connections:
            for road_id in (conn.incoming_road, conn.connecting_road):
                if road_id not in roads:
                    raise MapError(
                        f"junction {junction.id!r} connection {conn.id!r} names unknown road {road_id!r}",
                        element="connection",
                        line=conn.line,
                        source=root.source,
                    )
