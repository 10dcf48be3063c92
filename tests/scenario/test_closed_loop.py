"""Closed-loop scenarios: the simulator world and scorer, the planner pipeline and the planner core.

In process (the same cores the services run, without the bus) for speed; one run over real Zenoh
processes lives in tests/contract/test_simulation_contract.py. The agent drives on the localization
filter's estimate of the simulated GNSS / IMU / speedometer (the default), not on the true ego state.
"""

from __future__ import annotations

import msgspec
import pytest

from paas.maps.towns import maps_dir
from services.planner.core.planner import Planner
from services.planner.pipeline.agent import PipelineAgent
from services.planner.pipeline.core import CoreConfig, PipelineCore
from services.simulator.run import InProcessLocalization, SimRun, run_in_process
from services.simulator.world.scenario import load_scenario

pytestmark = [
    pytest.mark.scenario,
    pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}"),
]


def drive(name: str, seed: int | None = None, *, ground_truth_ego: bool = False):
    scenario = load_scenario(name)
    run = SimRun(scenario, seed, session="test")
    core = PipelineCore(run.world.roadmap, run.route, CoreConfig(speed_cap=scenario.speed_cap))
    localize = None if ground_truth_ego else InProcessLocalization(run)
    agent = PipelineAgent(core, Planner().plan, localize=localize)
    frames = []

    def record(gt):
        frames.append(gt)
        return agent(gt)

    return run_in_process(run, record), frames, agent


def test_stops_for_red_light_behind_queue_without_infraction():
    m, frames, agent = drive("red_light_queue", 1)
    assert m.end == "completed" and m.route_completion == pytest.approx(100.0)
    assert m.infractions == [], [i.kind for i in m.infractions]
    assert min(gt.ego.v for gt in frames[40:]) < 0.3, "it stopped (behind the queue at the red light)"
    assert agent.counts["planned"] + agent.counts["held"] > 0.9 * agent.counts["frames"]
    assert 0 < agent.counts["localizing"] < 40, "held still only until the filter converged"
    assert frames[agent.counts["localizing"] - 1].ego.v < 0.05, "the ego stood still until then"


def test_pedestrian_from_behind_parked_car_is_not_hit():
    m, _, _ = drive("pedestrian_behind_parked_car", 1)
    kinds = [i.kind for i in m.infractions]
    assert "collision_pedestrian" not in kinds and "collision_vehicle" not in kinds
    assert m.route_completion > 90.0


def test_closed_loop_is_deterministic():
    a, fa, _ = drive("jaywalker", 2)
    b, fb, _ = drive("jaywalker", 2)
    assert len(fa) == len(fb)
    assert all(msgspec.msgpack.encode(x) == msgspec.msgpack.encode(y) for x, y in zip(fa, fb, strict=True))
    assert (a.route_completion, a.infraction_penalty, a.end) == (b.route_completion, b.infraction_penalty, b.end)


def test_closed_loop_with_map_based_prediction():
    from services.simulator.evaluation import run_in_process as run_scenario

    m = run_scenario(load_scenario("red_light_runner"), 1, "planner", prediction=True)
    assert m.end == "completed"
    assert not [i for i in m.infractions if i.kind.startswith("collision")]
