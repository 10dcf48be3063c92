"""The stop-sign state machine on Town07: approach -> stop at the line -> standstill + wait + clear -> go."""

from __future__ import annotations

import math

import numpy as np
import pytest

from paas.maps import LaneKey
from schemas.session import Actor
from services.planner.pipeline.core import CoreConfig, PipelineCore
from tests.unit.planner_pipeline import scenes as sc

APPROACH, JUNCTION, EXIT = LaneKey("58", 0, -1), LaneKey("452", 0, -1), LaneKey("59", 0, -1)  # sign 1004
OPPOSITE_ENTRY = LaneKey("451", 0, 1)  # the other approach's lane through the same junction (sign 1005)
EGO_HALF = 2.25


@pytest.fixture(scope="module")
def town07(town):
    return town("Town07")


@pytest.fixture(scope="module")
def route(town07):
    return sc.route_through(town07, [APPROACH, JUNCTION, EXIT], back=80.0, ahead=30.0)


@pytest.fixture
def core(town07, route):
    return PipelineCore(town07, route, CoreConfig())


def _line_s(core) -> float:
    (sign,) = core.model.stop_signs
    return sign.s_line


def _kinds(req):
    """Stop kinds other than the route's goal (which is in reach here too)."""
    return [st.kind for st in req.stops if st.kind != "goal"]


def _at_line(core, route, tick, stamp, v=0.0, actors=()):
    """A frame with the ego's front bumper 1 m before the stop line."""
    return core.step(sc.frame(sc.ego_at(route, _line_s(core) - 1.0 - EGO_HALF, v=v), tick, stamp, actors))


def _crossing(town07, *, v=5.0):
    """A vehicle in the middle of the junction, crossing the ego's path."""
    lane = town07.lanes[JUNCTION]
    i = len(lane.x) // 2
    return Actor(id="crosser", kind="vehicle", x=lane.x[i], y=lane.y[i], yaw=lane.heading[i] + math.pi / 2, v=v)


def test_stop_sign_on_the_route_is_found_at_its_line(core, town07):
    (sign,) = core.model.stop_signs
    assert sign.id.startswith("1004@")
    entry = town07.lanes[JUNCTION]
    x, y = core.model.point(np.array([sign.s_line]), np.zeros(core.model.n))
    assert math.hypot(x[0] - entry.x[0], y[0] - entry.y[0]) < 0.1


def test_approaching_a_stop_sign_gives_a_stop_at_the_line(core, route, town07):
    req = core.step(sc.frame(sc.ego_at(route, 20.0, v=8.0)))
    (stop,) = req.stops
    assert stop.kind == "stop_sign"
    entry = town07.lanes[JUNCTION]
    assert math.hypot(stop.x - entry.x[0], stop.y - entry.y[0]) < 0.1
    assert core.stop_sign_states() == {core.model.stop_signs[0].id: "approach"}
    reply = sc.plan(req)
    assert reply.status == "ok", reply.error
    assert reply.stats.active_stop == pytest.approx(_line_s(core) - 20.0 - EGO_HALF, abs=0.6)


def test_stop_is_released_after_standstill_wait_and_clear_junction(core, route, town07):
    (sign_id,) = core.stop_sign_states()
    assert _kinds(_at_line(core, route, 200, 10.0)) == ["stop_sign"]  # standing at the line: waiting
    assert core.stop_sign_states()[sign_id] == "waiting"
    assert _kinds(_at_line(core, route, 210, 10.5)) == ["stop_sign"]  # not 1 s yet
    crossing = [_crossing(town07)]
    assert _kinds(_at_line(core, route, 222, 11.1, actors=crossing)) == ["stop_sign"]  # junction busy
    assert _kinds(_at_line(core, route, 224, 11.2)) == []  # clear: go
    assert core.stop_sign_states()[sign_id] == "released"
    assert _kinds(_at_line(core, route, 226, 11.3, v=0.5)) == []  # and it stays released
    req = _at_line(core, route, 228, 11.4, v=0.5)
    reply = sc.plan(req)
    assert reply.status == "ok" and reply.trajectory.v[-1] > 2.0  # drives off


def test_stop_sign_holds_until_the_ego_has_stopped(core, route):
    for k in range(40):  # rolling at 2 m/s near the line for 2 s: never a full stop
        assert _kinds(_at_line(core, route, 100 + k, 5.0 + 0.05 * k, v=2.0)) == ["stop_sign"]
    assert set(core.stop_sign_states().values()) == {"approach"}


def test_stopped_far_before_the_line_is_not_at_the_stop(core, route):
    ego = sc.ego_at(route, _line_s(core) - 20.0, v=0.0)  # e.g. queued behind a lead
    for k in range(40):
        assert _kinds(core.step(sc.frame(ego, 100 + k, 5.0 + 0.05 * k))) == ["stop_sign"]
    assert set(core.stop_sign_states().values()) == {"approach"}


def test_vehicles_that_do_not_conflict_do_not_block(core, route, town07):
    behind = sc.actor(route, _line_s(core) - 1.0 - 2 * EGO_HALF - 8.0, oid="queued", v=0.0)
    entry = town07.lanes[OPPOSITE_ENTRY]
    waiting = Actor(id="waiting", kind="vehicle", x=entry.x[0], y=entry.y[0], yaw=entry.heading[0], v=0.0)
    parked = Actor(id="cone", kind="static", x=entry.x[3], y=entry.y[3], yaw=0.0, v=0.0, length=0.4, width=0.4)
    _at_line(core, route, 200, 10.0)
    assert _kinds(_at_line(core, route, 222, 11.1, actors=[behind, waiting, parked])) == []


def test_a_road_user_standing_on_the_path_blocks(core, route, town07):
    lane = town07.lanes[JUNCTION]
    ped = Actor(id="ped", kind="pedestrian", x=lane.x[5], y=lane.y[5], yaw=0.0, v=0.0, length=0.5, width=0.5)
    _at_line(core, route, 200, 10.0)
    assert _kinds(_at_line(core, route, 222, 11.1, actors=[ped])) == ["stop_sign"]


def test_stop_sign_gives_up_waiting_after_the_limit(town07, route):
    core = PipelineCore(town07, route, CoreConfig(stop_sign_give_up_s=5.0))
    crossing = [_crossing(town07)]
    _at_line(core, route, 200, 10.0, actors=crossing)
    assert _kinds(_at_line(core, route, 280, 14.0, actors=crossing)) == ["stop_sign"]
    assert _kinds(_at_line(core, route, 302, 15.1, actors=crossing)) == []
