"""Every CARLA town loads, and the parse matches independent figures and known town facts.

Reference centreline totals come from an independent converter: Town01 6.42 km of driving
lanes including junction connectors (17.41 km counting border/shoulder and sidewalk lanes),
Town02 2.93 km (7.68 km); within 2 %.
"""

from __future__ import annotations

import time

import networkx as nx
import numpy as np
import pytest

from paas.maps import DRIVABLE_LANE_TYPES, load_map

TOWNS = ("Town01", "Town02", "Town04", "Town06", "Town07", "Town10HD")
WITH_EDGES = {"driving", "shoulder", "border", "sidewalk"}
REFERENCE_KM = {"Town01": (6.42, 17.41), "Town02": (2.93, 7.68)}
TRAFFIC_LIGHTS = {"Town01": 36, "Town02": 24}


@pytest.mark.parametrize("name", TOWNS)
def test_town_loads(town, name):
    roadmap = town(name)
    assert roadmap.odr.roads and roadmap.lanes and roadmap.graph.number_of_nodes() > 50
    assert roadmap.header.lat_0 == 0.0 and roadmap.header.lon_0 == 0.0
    assert roadmap.header.geo_reference.startswith("+proj=tmerc")
    # Linked lanes meet: every follow edge joins exit and entry points within 1 cm.
    gaps = [gap for *_, gap in roadmap.graph.edges(data="gap")]
    assert max(gaps) < 0.01


@pytest.mark.parametrize("name", sorted(REFERENCE_KM))
def test_centreline_km_matches_reference(town, name):
    roadmap = town(name)
    driving_km, all_km = REFERENCE_KM[name]
    assert roadmap.centreline_km({"driving"}) == pytest.approx(driving_km, rel=0.02)
    assert roadmap.centreline_km(WITH_EDGES) == pytest.approx(all_km, rel=0.02)


@pytest.mark.parametrize("name", sorted(TRAFFIC_LIGHTS))
def test_traffic_lights_and_no_stop_signs_or_crosswalks(town, name):
    roadmap = town(name)
    lights = roadmap.signals_of_kind("traffic_light")
    assert len(lights) == TRAFFIC_LIGHTS[name]
    assert all(s.dynamic and s.type == "1000001" for s in lights)
    assert not roadmap.signals_of_kind("stop") and not roadmap.signals_of_kind("yield")
    assert not roadmap.crosswalks


@pytest.mark.parametrize("name", ["Town07", "Town10HD"])
def test_stop_and_yield_signs(town, name):
    roadmap = town(name)
    assert roadmap.signals_of_kind("stop") and roadmap.signals_of_kind("yield")
    assert all(s.type == "206" and not s.dynamic for s in roadmap.signals_of_kind("stop"))


@pytest.mark.parametrize("name", ["Town04", "Town06", "Town07", "Town10HD"])
def test_crosswalks_lie_on_the_road(town, name):
    roadmap = town(name)
    assert roadmap.crosswalks
    for crosswalk in roadmap.crosswalks:
        assert crosswalk.polygon.shape[0] >= 4 and np.allclose(crosswalk.polygon[0], crosswalk.polygon[-1])
        cx, cy = crosswalk.centroid
        match = roadmap.nearest_lane(cx, cy)
        assert match is not None and match.offset < 6.0, crosswalk.id


@pytest.mark.parametrize("name", TOWNS)
def test_signals_control_drivable_lanes(town, name):
    roadmap = town(name)
    for signal in roadmap.signals_of_kind("traffic_light"):
        lanes = signal.controlled_lanes
        assert lanes, signal.id
        assert all(roadmap.lanes[k].type in DRIVABLE_LANE_TYPES for k in lanes)
        nearest = roadmap.nearest_lane(signal.x, signal.y)
        assert nearest is not None and nearest.offset < 15.0


def test_carla_traffic_lights_control_junction_entries(town):
    """Town01's lights are referenced from the connecting roads they govern (signalReference)."""
    roadmap = town("Town01")
    for signal in roadmap.signals_of_kind("traffic_light"):
        assert signal.references
        assert all(roadmap.lanes[k].in_junction for k in signal.controlled_lanes)


def test_town01_lane_graph_is_strongly_connected(town):
    roadmap = town("Town01")
    driving = [k for k, lane in roadmap.lanes.items() if lane.type == "driving"]
    component = max(nx.strongly_connected_components(roadmap.graph), key=len)
    assert len(component) >= 0.95 * len(driving)
    # Junction connectors link incoming and outgoing roads.
    assert any(roadmap.lanes[k].in_junction for k in component)


@pytest.mark.parametrize("name", ["Town04", "Town06", "Town10HD"])
def test_multi_lane_towns_have_lane_change_edges(town, name):
    kinds = {kind for *_, kind in town(name).graph.edges(data="kind")}
    assert kinds == {"follow", "lane_change"}


def test_nearest_lane_is_heading_aware(town):
    roadmap = town("Town01")
    lane = roadmap.lanes[("0", 0, -1)]
    road = roadmap.road("0")
    s = 18.0
    x, y, hdg = road.reference_line.pose_at(s)  # on the centre line between lanes -1 and 1
    with_flow = roadmap.nearest_lane(x, y, hdg)
    against = roadmap.nearest_lane(x, y, hdg + np.pi)
    assert with_flow.key == lane.key
    assert against.key == ("0", 0, 1)
    assert with_flow.heading_error < 0.1
    assert with_flow.offset == pytest.approx(lane.width[0] / 2, abs=0.05)
    assert with_flow.lateral > 0  # the centre line is to the left of a right-hand lane


def test_town01_speed_limits(town):
    lane = town("Town01").lanes[("0", 0, -1)]
    assert lane.speed[0] == pytest.approx(25 * 0.44704)


def test_town01_loads_within_two_seconds(town_path):
    path = town_path("Town01")
    start = time.perf_counter()
    load_map(path)
    assert time.perf_counter() - start < 2.0
