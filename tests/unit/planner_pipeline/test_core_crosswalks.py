"""PipelineCore's crosswalk hold: the ego waits before a crosswalk a pedestrian is on or about to reach.

Town10HD's crosswalk 1148 (outline x -57.7..-37.1, y -4.3..-1.7) crossed northwards at x = -41.5 by a
straight test route from y = -30 (so the crosswalk's entry is at route s ~ 25.7, its exit at ~ 28.3).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.session import Route
from services.planner.pipeline.core import CoreConfig, PipelineCore, _distance_to_polyline, _inside_polygon
from tests.unit.planner_pipeline import scenes as sc

X = -41.5
Y0 = -30.0


@pytest.fixture(scope="module")
def town10(town):
    return town("Town10HD")


@pytest.fixture(scope="module")
def route():
    y = np.arange(Y0, 20.0 + 1e-9, 0.5)
    return Route(session=sc.SESSION, town="Town10HD", x=[X] * y.size, y=y.tolist(), length=float(y[-1] - y[0]))


@pytest.fixture
def core(town10, route):
    return PipelineCore(town10, route, CoreConfig())


def _walker(x, y, v=0.0, yaw=0.0, oid="p1", kind="pedestrian"):
    return sc.Actor(id=oid, kind=kind, x=x, y=y, yaw=yaw, v=v, length=0.5, width=0.5)


def _holds(core, route, actors, s_ego=15.0, v=0.0):
    req = core.step(sc.frame(sc.ego_at(route, s_ego, v=v), actors=actors))
    return [st for st in req.stops if st.kind == "crosswalk"]


def test_geometry_helpers():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    inside = _inside_polygon(np.array([[1.0, 1.0], [3.0, 1.0], [1.0, -0.1], [0.1, 1.9]]), square)
    assert inside.tolist() == [True, False, False, True]
    dist, u = _distance_to_polyline(np.array([1.0, 5.0]), np.array([1.0, 0.0]), np.array([[0.0, 0.0], [4.0, 0.0]]))
    np.testing.assert_allclose(dist, [1.0, 1.0])
    np.testing.assert_allclose(u, [[0.0, -1.0], [-1.0, 0.0]])  # towards the nearest point (an end: 4, 0)


def test_the_route_across_the_crosswalk_is_found(core):
    (cw,) = core.model.crosswalks
    assert cw.id == "1148"
    assert cw.s_in == pytest.approx(-4.3 - Y0, abs=0.4)
    assert cw.s_out == pytest.approx(-1.7 - Y0, abs=0.4)


def test_no_pedestrian_no_hold(core, route):
    assert _holds(core, route, []) == []
    assert _holds(core, route, [_walker(X, -3.0, kind="vehicle")]) == []  # only people on foot


def test_a_pedestrian_on_the_path_across_holds_the_ego_before_the_entry(core, route):
    (hold,) = _holds(core, route, [_walker(X + 0.8, -3.0)])
    (cw,) = core.model.crosswalks
    assert math.hypot(hold.x - X, hold.y - (Y0 + cw.s_in - 0.5)) < 0.05  # 0.5 m before the entry, on the route


@pytest.mark.parametrize(
    ("x", "v", "yaw", "holds"),
    [
        (X - 5.5, 1.5, 0.0, True),  # 5.5 m off, walking towards the path: there in (5.5 - 1.65) / 1.5 = 2.6 s < 3 s
        (X - 5.5, 1.5, math.pi, False),  # walking away
        (X - 7.0, 1.5, 0.0, False),  # due in 3.6 s
        (X - 7.0, 2.0, 0.0, True),  # due in 2.7 s
        (X + 3.0, 0.0, 0.0, False),  # standing on the crosswalk but 3 m from the path: waits for the ego
        (X + 2.0, 0.2, math.pi, True),  # edging towards the path, 0.35 m from the corridor
        (X + 1.5, 0.0, 0.0, True),  # standing in the corridor
        (X + 1.5, 1.2, 0.0, False),  # in the corridor but walking off it, clear of the ego's half width
        (X + 1.0, 1.2, 0.0, True),  # walking off it, still within the ego's half width + 0.3 m
    ],
)
def test_a_walker_due_on_the_path_within_crosswalk_clear_s_holds_the_ego(core, route, x, v, yaw, holds):
    assert bool(_holds(core, route, [_walker(x, -3.0, v=v, yaw=yaw)])) is holds


def test_a_walker_off_the_crosswalk_does_not_hold(core, route):
    # on the sidewalk 3 m south of the crosswalk, walking towards the route
    assert _holds(core, route, [_walker(X - 3.0, -7.5, v=1.5, yaw=0.0)]) == []


def test_no_hold_once_the_front_is_past_the_entry(core, route):
    (cw,) = core.model.crosswalks
    s_ego = cw.s_in + 0.5 + 1.1 - 2.25  # front bumper 1.1 m past the hold line: committed
    assert _holds(core, route, [_walker(X + 0.8, -3.0)], s_ego=s_ego, v=1.0) == []


def test_the_hold_outlasts_the_last_blocking_frame_by_crosswalk_release_s(core, route):
    ego = sc.ego_at(route, 15.0, v=0.0)

    def holds(tick, actors):
        req = core.step(sc.frame(ego, tick=tick, actors=actors))
        return any(st.kind == "crosswalk" for st in req.stops)

    assert holds(1, [_walker(X + 0.8, -3.0)])  # stamp 0.05
    assert holds(2, [])  # the walker lost for a frame (merged with another by the tracker): still held
    assert holds(21, [])  # 1.0 s after the last blocking frame
    assert not holds(22, [])  # 1.05 s: released
