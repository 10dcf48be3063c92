"""The pipeline agent on the localization estimate: holds still until converged, never plans from ground truth."""

from __future__ import annotations

import msgspec
import pytest

from paas.maps.towns import maps_dir
from schemas.navigation import EgoEstimate
from services.planner.core.planner import Planner
from services.planner.pipeline.agent import PipelineAgent
from services.planner.pipeline.core import CoreConfig, PipelineCore
from services.simulator.run import SimRun
from services.simulator.world.scenario import load_scenario

pytestmark = pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}")


def test_holds_still_until_converged_then_plans_from_the_estimate():
    scenario = load_scenario("gnss_tunnel")
    run = SimRun(scenario, 1, session="t")
    gt = run.ground_truth()
    core = PipelineCore(run.world.roadmap, run.route, CoreConfig(speed_cap=scenario.speed_cap))
    feed: list[EgoEstimate | None] = [None]
    requests = []
    agent = PipelineAgent(core, Planner().plan, localize=lambda _gt: feed[0], on_request=requests.append)

    cmd = agent(gt)
    assert cmd.status == "fallback" and cmd.trajectory.t == [] and "no estimate" in cmd.note
    e = gt.ego
    feed[0] = EgoEstimate(session="t", stamp=gt.stamp, converged=False, x=e.x + 0.4, y=e.y - 0.3, yaw=e.yaw, v=0.0)
    cmd = agent(gt)
    assert cmd.trajectory.t == [] and "not converged" in cmd.note and agent.counts["localizing"] == 2
    assert not requests, "nothing planned while localizing"

    feed[0] = msgspec.structs.replace(feed[0], converged=True)
    later = msgspec.structs.replace(gt, tick=1, stamp=gt.stamp + 0.05)
    feed[0] = msgspec.structs.replace(feed[0], stamp=later.stamp)
    cmd = agent(later)
    assert cmd.status == "ok" and len(cmd.trajectory.t) > 10
    (req,) = requests
    assert (req.ego.x, req.ego.y) == pytest.approx((e.x + 0.4, e.y - 0.3)), "the estimate, not GroundTruth.ego"

    stale = msgspec.structs.replace(gt, tick=20, stamp=gt.stamp + 1.0)
    cmd = agent(stale)
    assert cmd.trajectory.t == [] and "old" in cmd.note, "a stale estimate holds the ego too"
