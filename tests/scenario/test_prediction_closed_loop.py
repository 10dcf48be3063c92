"""Closed loop: the map-based prediction prevents a collision that constant velocity causes (issue #4).

`oncoming_left_turn`: an oncoming car turns left across the ego's lane at a T-junction without
yielding. Predicted at constant velocity it stays in its own lane until it is already turning, and
the planner crashes into it; with the map-based prediction the turn is a hypothesis from the start
and the planner gives way. Both runs are the same scenario and seed, in process (no bus).
"""

from __future__ import annotations

import pytest

from services.simulator.evaluation import run_in_process
from services.simulator.world.scenario import load_scenario


@pytest.mark.timeout(240)
def test_prediction_prevents_the_collision_constant_velocity_causes(town_path):
    town_path("Town01")
    scenario = load_scenario("oncoming_left_turn")
    seed = scenario.seeds[0]
    cv = run_in_process(scenario, seed, "planner", prediction=False, localization=False)
    ours = run_in_process(scenario, seed, "planner", prediction=True, localization=False)
    cv_kinds = [i.kind for i in cv.infractions]
    our_kinds = [i.kind for i in ours.infractions]
    assert "collision_vehicle" in cv_kinds, cv_kinds  # the premise: constant velocity is not enough here
    assert not any(k.startswith("collision") for k in our_kinds), our_kinds
    assert ours.route_completion == pytest.approx(100.0)
    assert ours.driving_score > cv.driving_score
