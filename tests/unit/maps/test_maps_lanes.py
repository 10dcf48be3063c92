"""Lane offsets, widths, sections, directions and speeds on small synthetic maps (OpenDRIVE 9)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from paas.maps import LaneKey, RoadMap, parse_xodr
from paas.maps.geometry import Spiral, wrap_angle
from paas.maps.lanes import lane_width
from paas.maps.parser import speed_to_mps

# Straight road along +x, 100 m: laneOffset 0.5 m, two lane sections (split at s=40), lane -1 with
# two width records (3.0 m, then widening by 0.05 m/m from sOffset 20), lane -2 appears in section 1.
TWO_SECTIONS = """
<road id="7" length="100" junction="-1">
  <type s="0" type="town"><speed max="50" unit="km/h"/></type>
  <type s="60" type="town"><speed max="30" unit="mph"/></type>
  <planView><geometry s="0" x="0" y="0" hdg="0" length="100"><line/></geometry></planView>
  <lanes>
    <laneOffset s="0" a="0.5" b="0" c="0" d="0"/>
    <laneSection s="0">
      <left><lane id="1" type="driving" level="false">
        <link><successor id="1"/></link><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></left>
      <center><lane id="0" type="none" level="false"/></center>
      <right>
        <lane id="-1" type="driving" level="false"><link><successor id="-1"/></link>
          <width sOffset="0" a="3.0" b="0" c="0" d="0"/>
          <width sOffset="20" a="3.0" b="0.05" c="0" d="0"/></lane>
        <lane id="-2" type="sidewalk" level="false"><width sOffset="0" a="2" b="0" c="0" d="0"/></lane>
      </right>
    </laneSection>
    <laneSection s="40" singleSide="false">
      <left><lane id="1" type="driving" level="false">
        <link><predecessor id="1"/></link><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></left>
      <center><lane id="0" type="none" level="false"/></center>
      <right>
        <lane id="-1" type="driving" level="false"><link><predecessor id="-1"/></link>
          <width sOffset="0" a="4.0" b="0" c="0" d="0"/>
          <speed sOffset="10" max="5" unit="m/s"/></lane>
        <lane id="-2" type="driving" level="false"><width sOffset="0" a="0" b="0.1" c="0" d="0"/></lane>
        <lane id="-3" type="shoulder" level="false"><width sOffset="0" a="1" b="0" c="0" d="0"/></lane>
      </right>
    </laneSection>
  </lanes>
</road>
"""


@pytest.fixture(scope="module")
def two_sections(xodr) -> RoadMap:
    return RoadMap(parse_xodr(xodr(TWO_SECTIONS)), step=0.5)


def test_width_records_by_s_offset(two_sections):
    road = two_sections.road("7")
    key = LaneKey("7", 0, -1)
    np.testing.assert_allclose(lane_width(road, key, [0.0, 10.0, 20.0, 30.0, 39.0]), [3, 3, 3, 3.5, 3.95])
    assert lane_width(road, LaneKey("7", 1, -2), 50.0)[0] == pytest.approx(1.0)  # sOffset is per section
    assert two_sections.lanes[key].width_at(30.0) == pytest.approx(3.5, abs=1e-9)


def test_lane_offset_and_widths_place_centrelines(two_sections):
    lanes = two_sections.lanes
    # t(centre of -1) = offset - w/2 ; road runs along +x so y == t.
    first = lanes[LaneKey("7", 0, -1)]
    assert first.y[0] == pytest.approx(0.5 - 1.5)
    left = lanes[LaneKey("7", 0, 1)]
    np.testing.assert_allclose(left.y, 0.5 + 1.75)
    sidewalk = lanes[LaneKey("7", 0, -2)]
    assert sidewalk.y[0] == pytest.approx(0.5 - 3.0 - 1.0)
    widening = lanes[LaneKey("7", 1, -2)]
    i = int(np.argmin(np.abs(widening.s - 60.0)))
    assert widening.y[i] == pytest.approx(0.5 - 4.0 - 1.0, abs=1e-9)  # width 2.0 at ds=20
    # Borders bracket the centreline by half a width, left/right as seen by the driver.
    np.testing.assert_allclose(first.left_boundary[:, 1] - first.y, first.width / 2)
    np.testing.assert_allclose(left.left_boundary[:, 1] - left.y, -left.width / 2)  # drives towards -x


def test_sections_and_directions(two_sections):
    road = two_sections.road("7")
    assert [(s.s, s.s_end) for s in road.sections] == [(0.0, 40.0), (40.0, 100.0)]
    right = two_sections.lanes[LaneKey("7", 0, -1)]
    left = two_sections.lanes[LaneKey("7", 0, 1)]
    assert right.forward and not left.forward
    assert right.heading[0] == pytest.approx(0.0)
    assert abs(left.heading[0]) == pytest.approx(math.pi)
    assert left.s[0] > left.s[-1]  # driving order runs against s
    assert right.length == pytest.approx(20.0 + math.hypot(20.0, 0.5))  # widens 3 -> 4 m from s=20
    assert np.diff(right.s).max() <= 0.5 + 1e-9


def test_lane_links_across_sections_follow_driving_direction(two_sections):
    g = two_sections.graph
    assert g.has_edge(LaneKey("7", 0, -1), LaneKey("7", 1, -1))
    assert g.has_edge(LaneKey("7", 1, 1), LaneKey("7", 0, 1))
    assert not g.has_edge(LaneKey("7", 1, -1), LaneKey("7", 0, -1))
    assert LaneKey("7", 0, -2) not in g  # sidewalks are not in the driving graph
    change = g.edges[LaneKey("7", 1, -1), LaneKey("7", 1, -2)]
    assert change["kind"] == "lane_change"


def test_speed_limits_road_and_lane(two_sections):
    lane = two_sections.lanes[LaneKey("7", 1, -1)]
    at = {float(s): float(v) for s, v in zip(lane.s, lane.speed, strict=True)}
    assert at[45.0] == pytest.approx(50 / 3.6)  # road type record, km/h
    assert at[55.0] == pytest.approx(5.0)  # lane <speed> overrides from sOffset 10
    left = two_sections.lanes[LaneKey("7", 1, 1)]
    assert left.speed[0] == pytest.approx(30 * 0.44704)  # from s=60 on, mph


@pytest.mark.parametrize(
    ("value", "unit", "mps"),
    [("10", "m/s", 10.0), ("36", "km/h", 10.0), ("25", "mph", 11.176), ("7", None, 7.0), ("no limit", "mph", None)],
)
def test_speed_units(value, unit, mps):
    result = speed_to_mps(value, unit, node=None)
    assert result == (pytest.approx(mps) if mps is not None else None)


def test_left_hand_traffic_rule_flips_directions(xodr, road):
    doc = xodr(road("1", attrs='rule="LHT"'))
    roadmap = RoadMap(parse_xodr(doc))
    assert roadmap.lanes[LaneKey("1", 0, 1)].forward
    assert not roadmap.lanes[LaneKey("1", 0, -1)].forward


def test_border_records_give_outer_border_when_no_width(xodr):
    doc = xodr("""
    <road id="1" length="20" junction="-1">
      <planView><geometry s="0" x="0" y="0" hdg="0" length="20"><line/></geometry></planView>
      <lanes><laneSection s="0">
        <center><lane id="0" type="none" level="false"/></center>
        <right>
          <lane id="-1" type="driving" level="false"><width sOffset="0" a="3" b="0" c="0" d="0"/></lane>
          <lane id="-2" type="driving" level="false"><border sOffset="0" a="-5" b="-0.1" c="0" d="0"/></lane>
        </right>
      </laneSection></lanes>
    </road>""")
    road = parse_xodr(doc).roads["1"]
    np.testing.assert_allclose(lane_width(road, LaneKey("1", 0, -2), [0.0, 10.0]), [2.0, 3.0])


def test_curved_road_lane_heading_matches_polyline(xodr):
    end = [float(v[0]) for v in Spiral(0.0, 0.0, 0.0, 0.0, 30.0, 0.0, 0.05).evaluate(np.array([30.0]))]
    doc = xodr(f"""
    <road id="1" length="60" junction="-1">
      <planView>
        <geometry s="0" x="0" y="0" hdg="0" length="30"><spiral curvStart="0" curvEnd="0.05"/></geometry>
        <geometry s="30" x="{end[0]}" y="{end[1]}" hdg="{end[2]}" length="30"><arc curvature="0.05"/></geometry>
      </planView>
      <lanes>
        <laneOffset s="0" a="0" b="0.02" c="0" d="0"/>
        <laneSection s="0">
        <left><lane id="1" type="driving" level="false"><width sOffset="0" a="3" b="0.05" c="0" d="0"/></lane></left>
        <center><lane id="0" type="none" level="false"/></center>
        <right><lane id="-1" type="driving" level="false"><width sOffset="0" a="3" b="0" c="0" d="0"/></lane></right>
      </laneSection></lanes>
    </road>""")
    roadmap = RoadMap(parse_xodr(doc), step=0.1)
    for lane in roadmap.lanes.values():
        chord = np.arctan2(np.diff(lane.y), np.diff(lane.x))
        mid_heading = lane.heading[:-1] + 0.5 * wrap_angle(np.diff(lane.heading))
        assert np.abs(wrap_angle(chord - mid_heading)).max() < 1e-3, lane.key
