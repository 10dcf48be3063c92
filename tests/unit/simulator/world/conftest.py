"""Shared fixtures for the simulator world tests: CARLA towns, a synthetic straight road, scenarios.

Helpers are fixtures (not imports from this file), like tests/unit/maps, so the tests run under any
pytest import mode beside other folders' conftest.py files.  Tests needing a CARLA town skip loudly
when shared/maps/carla is absent.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from paas.maps import RoadMap, parse_xodr
from schemas.planner import Trajectory
from schemas.session import AgentCommand
from services.simulator.world.scenario import Point, Pose, Scenario, TrafficSpec

_STRAIGHT = """<?xml version="1.0" encoding="UTF-8"?>
<OpenDRIVE>
<header revMajor="1" revMinor="4" name="straight" vendor="paas"/>
<road id="1" length="{length}" junction="-1">
  <link/>
  <planView><geometry s="0" x="0" y="0" hdg="0" length="{length}"><line/></geometry></planView>
  <lanes><laneSection s="0">
    <left>
      <lane id="2" type="sidewalk" level="false"><link/><width sOffset="0" a="3.0" b="0" c="0" d="0"/></lane>
      <lane id="1" type="driving" level="false"><link/><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>
    </left>
    <center><lane id="0" type="none" level="false"/></center>
    <right>
      <lane id="-1" type="driving" level="false"><link/><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>
      <lane id="-2" type="sidewalk" level="false"><link/><width sOffset="0" a="3.0" b="0" c="0" d="0"/></lane>
    </right>
  </laneSection></lanes>
</road>
</OpenDRIVE>
"""


@pytest.fixture(scope="session")
def straight_map() -> RoadMap:
    """A 2 km straight road along +x: driving lanes -1 (eastbound) and 1, sidewalks -2 and 2."""
    return RoadMap(parse_xodr(_STRAIGHT.format(length=2000.0)))


@pytest.fixture(scope="session")
def make_scenario():
    """``make_scenario(town, start=(x, y, yaw), goal=(x, y), **fields)`` -> a Scenario built in code."""

    def make(town: str, start, goal, *, vehicles=0, pedestrians=0, around=None, radius=120.0, **fields) -> Scenario:
        traffic = TrafficSpec(
            vehicles=vehicles,
            pedestrians=pedestrians,
            radius=radius,
            around=Point(*around) if around is not None else None,
            crossing_probability=fields.pop("crossing_probability", 0.3),
        )
        return Scenario(
            name=fields.pop("name", "test"),
            description="built by a test",
            town=town,
            start=Pose(*start),
            goal=Point(*goal),
            traffic=traffic,
            **fields,
        )

    return make


def _follow(world, speed: float) -> AgentCommand:
    """A 5 s trajectory along the world's route from the ego's projection, accelerating to ``speed``."""
    mr = world.map_route
    s0 = float(mr.s[world._route_k])
    v = world.ego.state.v
    t = np.arange(0.0, 5.0001, 0.1)
    vv = np.minimum(speed, v + 1.5 * t)
    s = s0 + np.concatenate(([0.0], np.cumsum(0.5 * (vv[1:] + vv[:-1]) * 0.1)))
    s = np.minimum(s, mr.s[-1])
    heading = np.unwrap(mr.heading)
    h = np.interp(s, mr.s, heading)
    ds = np.maximum(np.gradient(s), 1e-3)
    vel = np.gradient(s) / 0.1
    traj = Trajectory(
        t=t.tolist(),
        x=np.interp(s, mr.s, mr.x).tolist(),
        y=np.interp(s, mr.s, mr.y).tolist(),
        yaw=h.tolist(),
        v=vel.tolist(),
        a=np.gradient(vel, 0.1).tolist(),
        kappa=(np.gradient(h) / ds).tolist(),
    )
    return AgentCommand(session="test", tick=world.tick, stamp=world.time, trajectory=traj)


@pytest.fixture(scope="session")
def follow():
    """``follow(world, speed)`` -> an AgentCommand driving the route at ``speed``, blind to everything."""
    return _follow


@pytest.fixture(scope="session")
def scenario_text():
    """``scenario_text(extra_yaml)`` -> a valid scenario document (Town01) with extra top-level YAML."""

    def make(extra: str = "") -> str:
        base = textwrap.dedent(
            """\
            name: sample
            description: a sample scenario
            town: Town01
            seeds: [1, 2, 3]
            start: {x: 255.6, y: -2.0, yaw: 0.0}
            goal: {x: 345.0, y: -2.0}
            """
        )
        return base + textwrap.dedent(extra)

    return make


@pytest.fixture(scope="session")
def angle_close():
    """``angle_close(a, b, tol)``: angles equal modulo 2 pi."""

    def close(a: float, b: float, tol: float = 1e-6) -> bool:
        return abs(math.atan2(math.sin(a - b), math.cos(a - b))) <= tol

    return close
