"""Fixtures for the Leaderboard scorer tests: CARLA towns, a synthetic straight road, frame builders.

Helpers are exposed as fixtures (not imported from this file) so the tests work under any
pytest import mode and beside other test folders' conftest.py files.

The synthetic world: one straight road along +x from (0, 0), two 3.5 m driving lanes.
Lane ``1:0:-1`` (right of the reference line) is driven towards +x with its centre at
y = -1.75; lane ``1:0:1`` (centre y = +1.75) is driven towards -x.  Routes follow lane -1
from x = 0 with a point every 0.5 m.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from paas.maps import RoadMap, parse_xodr
from schemas.session import Actor, EgoTruth, GroundTruth, Route, TrafficLight

DT = 0.05
LANE_Y = -1.75


@cache
def _straight_map(length: float) -> RoadMap:
    lane = '<lane id="{id}" type="driving" level="false"><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>'
    xml = f"""<?xml version="1.0" encoding="UTF-8"?>
<OpenDRIVE>
<header revMajor="1" revMinor="4" name="straight" vendor="paas"/>
<road id="1" length="{length}" junction="-1">
  <link/>
  <planView><geometry s="0" x="0" y="0" hdg="0" length="{length}"><line/></geometry></planView>
  <lanes><laneSection s="0">
    <left>{lane.format(id=1)}</left>
    <center><lane id="0" type="none" level="false"/></center>
    <right>{lane.format(id=-1)}</right>
  </laneSection></lanes>
</road>
</OpenDRIVE>
"""
    return RoadMap(parse_xodr(xml))


@pytest.fixture(scope="session")
def straight_map():
    """``straight_map(length=1600.0)`` -> RoadMap of the synthetic straight road (see module doc)."""
    return lambda length=1600.0: _straight_map(float(length))


def _straight_route(length: float = 200.0, session: str = "s") -> Route:
    n = round(length / 0.5) + 1
    x = [0.5 * i for i in range(n)]
    return Route(session=session, town="straight", x=x, y=[LANE_Y] * n, lanes=["1:0:-1"] * n, length=length)


@pytest.fixture(scope="session")
def straight_route():
    """``straight_route(length=200.0)`` -> Route along lane 1:0:-1 from x = 0, a point every 0.5 m."""
    return _straight_route


def _frame(
    k: int,
    x: float,
    y: float = LANE_Y,
    yaw: float = 0.0,
    v: float = 10.0,
    *,
    actors: list[Actor] | None = None,
    lights: list[TrafficLight] | None = None,
) -> GroundTruth:
    ego = EgoTruth(x=x, y=y, yaw=yaw, v=v, length=4.5, width=1.8)
    return GroundTruth(session="s", tick=k, stamp=k * DT, ego=ego, actors=actors or [], traffic_lights=lights or [])


@pytest.fixture(scope="session")
def frame():
    """``frame(k, x, y=-1.75, yaw=0, v=10, actors=[], lights=[])`` -> GroundTruth at stamp k * 0.05 s.

    The ego box is 4.5 m x 1.8 m (EgoTruth defaults).
    """
    return _frame


def _route_from_plan(plan, session: str = "s") -> Route:
    lanes = [f"{plan.lanes[i].road}:{plan.lanes[i].section}:{plan.lanes[i].lane}" for i in plan.lane_index]
    return Route(
        session=session,
        town="town",
        x=[float(v) for v in plan.x],
        y=[float(v) for v in plan.y],
        lanes=lanes,
        length=plan.length,
    )


@pytest.fixture(scope="session")
def route_from_plan():
    """``route_from_plan(paas.maps.Route)`` -> schemas Route (the global plan on the wire)."""
    return _route_from_plan


def _pose_along(plan, s: float) -> tuple[float, float, float]:
    """(x, y, heading) at arc length s of a planned route (linear interpolation of its samples)."""
    s = float(np.clip(s, 0.0, plan.length))
    heading = np.unwrap(plan.heading)
    return (
        float(np.interp(s, plan.s, plan.x)),
        float(np.interp(s, plan.s, plan.y)),
        float(np.interp(s, plan.s, heading)),
    )


@pytest.fixture(scope="session")
def pose_along():
    """``pose_along(plan, s)`` -> (x, y, heading) of the ego centre at arc length s of a planned route."""
    return _pose_along
