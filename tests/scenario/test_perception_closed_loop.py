"""Closed loop on perception (issue #7), in process: the agent sees only what the LiDAR + camera cores report.

The ego's state comes from the localization filter, the actors from the LiDAR tracker and the traffic
lights from the camera recogniser (InProcessPerception, the same cores the services run); ground truth
only scores. Two of the paper's hard cases: the queue at a red light (the light must be read from the
camera, the queue tracked from the LiDAR) and the pedestrian stepping out behind a parked car (the
blind spot: it is tracked only once it appears; the ego must not hit it).
"""

from __future__ import annotations

import pytest

from services.planner.core.planner import Planner
from services.planner.pipeline.agent import PipelineAgent
from services.planner.pipeline.core import CoreConfig, PipelineCore
from services.prediction import Predictor
from services.simulator.run import InProcessLocalization, InProcessPerception, SimRun, run_in_process
from services.simulator.world.scenario import load_scenario


def drive_on_perception(name: str):
    scenario = load_scenario(name)
    run = SimRun(scenario, scenario.seeds[0], session="perception-loop")
    predictor = Predictor(run.world.roadmap)
    perceive = InProcessPerception(run)
    requests = []
    agent = PipelineAgent(
        PipelineCore(run.world.roadmap, run.route, CoreConfig(speed_cap=scenario.speed_cap)),
        Planner().plan,
        predict=lambda gt: (predictor.predict(gt), gt.stamp),
        localize=InProcessLocalization(run),
        perceive=perceive,
        on_request=requests.append,
    )
    return run_in_process(run, agent), perceive, requests


@pytest.mark.timeout(300)
def test_red_light_queue_on_perception(town_path):
    town_path("Town01")
    m, perceive, requests = drive_on_perception("red_light_queue")
    assert m.end == "completed" and m.infractions == [], m.infractions
    assert perceive.timing["tracks"] and perceive.timing["lights"], "both sensors were processed"
    ids = {str(o.id) for r in requests for o in r.obstacles}
    assert ids and all(i.startswith("trk-") for i in ids), "obstacles are tracks, never true actors"
    assert any(s.kind == "red_light" for r in requests for s in r.stops), "the camera's red light stopped the ego"


@pytest.mark.timeout(300)
def test_pedestrian_behind_parked_car_on_perception(town_path):
    town_path("Town10HD")
    m, perceive, requests = drive_on_perception("pedestrian_behind_parked_car")
    kinds = [i.kind for i in m.infractions]
    assert not any(k.startswith("collision") for k in kinds), kinds
    # On this seed the pedestrian standing against the van merges with it into one too-wide box that the
    # stopped ego already touches; the planner's start-overlap rule lets it drive on without closing in.
    assert m.end == "completed", (m.end, m.route_completion)
    pedestrians = {str(o.id) for r in requests for o in r.obstacles if o.kind == "pedestrian"}
    assert pedestrians, "the pedestrian was tracked and planned around"
    assert not any(a.id.startswith("trk-") for a in perceive.run.ground_truth().actors), "truth keeps its own ids"
