"""ScoreKeeper on real CARLA towns: a clean junction crossing, a red light, a stop sign.

Town01 light 362 governs the junction connectors 40:0:-1 and 46:0:-1 (its signal references),
which both start at the stop line (348.23, 2.00) at the end of the approach lane 0:0:-1.
Town07 stop 983 governs connectors 151:0:-1 and 153:0:-1 leaving approach lane 1:0:-1;
CARLA puts its stop boxes (half-size 0.45 x 3.1 m lane width = 1.395 m) at the connectors' start.
The ego follows the planned route exactly (pose = route point, heading = route heading).
"""

from __future__ import annotations

import numpy as np
import pytest

from paas.maps import LaneKey, plan_route
from schemas.session import EgoTruth, GroundTruth, TrafficLight
from services.simulator.scoring import ScoreKeeper
from services.simulator.scoring.mapview import MapView

DT = 0.05


def _crossing(roadmap, connector: LaneKey, before: float = 40.0, after: float = 30.0):
    """Planned route from ``before`` m up the approach lane of ``connector`` to ``after`` m past it."""
    approach = roadmap.lanes[next(iter(roadmap.graph.predecessors(connector)))]
    exit_lane = roadmap.lanes[next(iter(roadmap.graph.successors(connector)))]
    i = int(np.searchsorted(approach.distance, max(0.0, approach.length - before)))
    j = int(np.searchsorted(exit_lane.distance, after))
    plan = plan_route(roadmap, (approach.x[i], approach.y[i], approach.heading[i]), (exit_lane.x[j], exit_lane.y[j]))
    assert connector in plan.lanes
    return plan


def _drive(sk, plan, pose_along, speeds, lights=(), ticks=4000):
    """Follow the route at speed ``speeds(s, k)`` m/s until the route ends; returns the ego's s per tick."""
    s, trace = 0.0, []
    for k in range(ticks):
        v = speeds(s, k)
        x, y, yaw = pose_along(plan, s)
        sk.update(
            GroundTruth(
                session="s", tick=k, stamp=k * DT, ego=EgoTruth(x=x, y=y, yaw=yaw, v=v), traffic_lights=list(lights)
            )
        )
        trace.append(s)
        if sk.finished:
            break
        s += v * DT
    return trace


def test_town01_junction_crossing_without_infractions_scores_ds_equal_rc(town, route_from_plan, pose_along):
    roadmap = town("Town01")
    plan = _crossing(roadmap, LaneKey("40", 0, -1))
    sk = ScoreKeeper(route_from_plan(plan), roadmap, scenario="junction", seed=1, session="s")
    _drive(sk, plan, pose_along, lambda s, k: 8.0)
    m = sk.metrics()
    assert m.end == "completed" and m.infractions == []
    assert (m.route_completion, m.infraction_penalty, m.driving_score) == (100.0, 1.0, 100.0)

    # Stopping half-way: DS still equals RC.
    half = ScoreKeeper(route_from_plan(plan), roadmap, scenario="junction", seed=1, session="s")
    _drive(half, plan, pose_along, lambda s, k: 8.0 if s < plan.length / 2 else 0.0, ticks=400)
    m = half.close()
    assert m.infractions == [] and m.driving_score == pytest.approx(m.route_completion)
    assert m.route_completion == pytest.approx(50.0, abs=1.0)


def _light(state: str) -> TrafficLight:
    return TrafficLight(
        id="362",
        state=state,
        x=348.75,
        y=4.48,
        stop_x=[348.2311, 348.2311],
        stop_y=[1.9993, 1.9993],
        lanes=["40:0:-1", "46:0:-1"],
    )


@pytest.mark.parametrize(("state", "expected"), [("red", ["red_light"]), ("green", [])])
def test_town01_red_light_on_junction_connectors(town, route_from_plan, pose_along, state, expected):
    roadmap = town("Town01")
    plan = _crossing(roadmap, LaneKey("40", 0, -1))
    sk = ScoreKeeper(route_from_plan(plan), roadmap, scenario="light", seed=0, session="s")
    trace = _drive(sk, plan, pose_along, lambda s, k: 8.0, lights=[_light(state)])
    m = sk.metrics()
    assert [i.kind for i in m.infractions] == expected
    if expected:
        # The stop line lies ~ 40 m along the route; the run is registered when the tail segment
        # (0.8 x 2.25 m = 1.8 m behind the centre) reaches it: centre 1.8-2.2 m past it at 0.4 m/tick.
        line_s = plan.s[int(np.argmin(np.hypot(plan.x - 348.2311, plan.y - 1.9993)))]
        s_at = trace[round(m.infractions[0].stamp / DT)]
        assert 1.8 - 1e-6 <= s_at - line_s <= 2.2 + 0.05
        assert m.infraction_penalty == pytest.approx(0.7) and m.driving_score == pytest.approx(70.0)


def test_town07_stop_boxes_sit_at_the_connector_entries(town):
    view = MapView(town("Town07"))
    stop = next(s for s in view.stop_signs() if s.id == "983")
    first, second = stop.boxes
    assert (first.x, first.y) == pytest.approx((-192.1965, -48.4623), abs=1e-3)  # clamped to 151's start
    assert first.half == pytest.approx(0.45 * 3.1, abs=1e-3)
    # 153's reference sits 3.05 m in: its box centre is one half-size upstream of it.
    assert np.hypot(second.x - first.x, second.y - first.y) == pytest.approx(3.0462 - 1.3950, abs=0.05)
    assert len(view.stop_signs()) == 19


def _stop_speed(plan, stop_at: float | None):
    """8 m/s, or a stop at arc length ``stop_at`` held for 1 s (20 ticks) before going on."""
    held = {"ticks": 0}

    def speed(s: float, k: int) -> float:
        if stop_at is not None and s >= stop_at and held["ticks"] < 20:
            held["ticks"] += 1
            return 0.0
        return 8.0

    return speed


@pytest.mark.parametrize(
    ("stop_before_line", "expected"), [(None, ["stop_sign"]), (3.0, []), (0.0, []), (25.0, ["stop_sign"])]
)
def test_town07_stop_sign(town, route_from_plan, pose_along, stop_before_line, expected):
    roadmap = town("Town07")
    plan = _crossing(roadmap, LaneKey("151", 0, -1))
    line_s = plan.s[int(np.argmin(np.hypot(plan.x + 192.1965, plan.y + 48.4623)))]
    stop_at = None if stop_before_line is None else line_s - stop_before_line
    sk = ScoreKeeper(route_from_plan(plan), roadmap, scenario="stop", seed=0, session="s")
    _drive(sk, plan, pose_along, _stop_speed(plan, stop_at))
    m = sk.metrics()
    assert m.end == "completed"
    assert [i.kind for i in m.infractions] == expected
    if expected:
        assert m.infractions[0].actor == "983" and m.infraction_penalty == pytest.approx(0.8)
