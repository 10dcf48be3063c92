"""PipelineAgent: replans every replan_period_s, holds the last good plan in between, never silent."""

from __future__ import annotations

import pytest

from paas.maps import LaneKey
from schemas.planner import PlanReply
from services.planner.core.planner import Planner
from services.planner.pipeline.agent import PipelineAgent
from services.planner.pipeline.core import CoreConfig, PipelineCore
from tests.unit.planner_pipeline import scenes as sc

LANES = [LaneKey("1", 0, 1), LaneKey("41", 0, 1), LaneKey("0", 0, 1)]  # Town01, straight through a junction


@pytest.fixture(scope="module")
def town01(town):
    return town("Town01")


@pytest.fixture(scope="module")
def route(town01):
    return sc.route_through(town01, LANES, back=90.0, ahead=30.0)


def test_replans_at_the_period_and_holds_in_between(town01, route):
    core = PipelineCore(town01, route, CoreConfig(replan_period_s=0.1))
    calls = []
    planner = Planner()

    def plan(req):
        calls.append(req.stamp)
        return planner.plan(req)

    agent = PipelineAgent(core, plan)
    ego = sc.ego_at(route, 20.0, v=5.0)
    commands = [agent(sc.frame(ego, tick=k, stamp=0.05 * k)) for k in range(6)]
    assert [round(c, 2) for c in calls] == [0.0, 0.1, 0.2], "planned at 10 Hz on a 20 Hz clock"
    assert [c.tick for c in commands] == list(range(6)), "every tick answered"
    assert commands[1].trajectory == commands[0].trajectory and commands[1].stamp == commands[0].stamp
    assert agent.counts["held"] == 3


def test_planner_exception_becomes_a_braking_fallback(town01, route):
    def broken(_req) -> PlanReply:
        raise RuntimeError("planner down")

    agent = PipelineAgent(PipelineCore(town01, route), broken)
    c = agent(sc.frame(sc.ego_at(route, 20.0, v=5.0)))
    assert c.status == "fallback" and c.mode == "emergency_stop" and "planner down" in c.note
    assert c.trajectory.v[-1] == 0.0


@pytest.mark.parametrize(("period", "held"), [(0.1, 1), (0.15, 2), (0.05, 0)])
def test_a_fresh_plan_announces_exactly_the_frames_it_is_held_for(town01, route, period, held):
    """announce_holds(dt): the plan's command says how many of the next frames `_hold` answers with it —
    what a lockstep simulator then steps without waiting (AgentCommand.hold_ticks) must be what the agent does."""
    core = PipelineCore(town01, route, CoreConfig(replan_period_s=period))
    agent = PipelineAgent(core, Planner().plan)
    assert agent.announce_holds(0.05) == held
    ego = sc.ego_at(route, 20.0, v=5.0)
    commands = [agent(sc.frame(ego, tick=k, stamp=0.05 * k)) for k in range(7)]
    k = 0
    while k < len(commands):
        plan = commands[k]
        assert plan.note == "" and plan.status == "ok" and plan.hold_ticks == held, k
        for j in range(1, held + 1):  # the announced frames: the held plan, announcing nothing itself
            if k + j < len(commands):
                c = commands[k + j]
                assert c.note == "held until the next replan" and c.hold_ticks == 0
                assert c.trajectory is plan.trajectory and c.stamp == plan.stamp
        k += held + 1
    agent.announce_holds(None)
    assert agent(sc.frame(ego, tick=7, stamp=0.35)).hold_ticks == 0  # nothing announced outside lockstep


def test_a_fallback_announces_no_hold(town01, route):
    def broken(_req) -> PlanReply:
        raise RuntimeError("planner down")

    agent = PipelineAgent(PipelineCore(town01, route), broken)
    agent.announce_holds(0.05)
    assert agent(sc.frame(sc.ego_at(route, 20.0, v=5.0))).hold_ticks == 0
