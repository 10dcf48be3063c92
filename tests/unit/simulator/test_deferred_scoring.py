"""The lockstep service scores a frame after publishing it (`SimRun.advance(defer_score=True)` +
`score_pending()`): the scores must be exactly those of scoring inside `advance`, frame by frame."""

from __future__ import annotations

import msgspec
import pytest

from services.planner.pipeline.agent import PipelineAgent
from services.planner.pipeline.baseline import baseline_plan
from services.planner.pipeline.core import CoreConfig, PipelineCore
from services.simulator.run import SimRun
from services.simulator.world.scenario import SCENARIO_DIR, load_scenario

TICKS = 160


def _agent(run: SimRun) -> PipelineAgent:
    core = PipelineCore(run.world.roadmap, run.route, CoreConfig(speed_cap=run.scenario.speed_cap))
    return PipelineAgent(core, baseline_plan)


def _strip(m) -> dict:
    d = msgspec.to_builtins(m)
    d.pop("wall_time", None)
    return d


@pytest.mark.timeout(60)
def test_deferred_scoring_gives_the_same_scores_frame_by_frame():
    scenario = load_scenario(f"{SCENARIO_DIR}/static_obstacle.yaml")
    now, later = SimRun(scenario, 1), SimRun(scenario, 1)
    agent_now, agent_later = _agent(now), _agent(later)
    progressed = False
    for _ in range(TICKS):
        # the service's order: publish frame k, score it, wait for the agent's command, advance
        later.score_pending()
        assert later.finished == now.finished
        if now.finished:
            break
        cmd_now, cmd_later = agent_now(now.ground_truth()), agent_later(later.ground_truth())
        assert msgspec.to_builtins(cmd_now) == msgspec.to_builtins(cmd_later)
        now.advance(cmd_now)
        later.advance(cmd_later, defer_score=True)
        assert later.ground_truth() == now.ground_truth()
        # metrics() scores a deferred frame first: never a stale score
        assert _strip(later.metrics()) == _strip(now.metrics())
        progressed = progressed or now.metrics().route_completion > 0.0
    assert progressed, "the run must get somewhere for the comparison to mean anything"


def test_unscored_frame_lags_until_score_pending():
    scenario = load_scenario(f"{SCENARIO_DIR}/static_obstacle.yaml")
    run = SimRun(scenario, 1)
    agent = _agent(run)
    for _ in range(40):
        run.advance(agent(run.ground_truth()))
    before = run.keeper.metrics().sim_time
    run.advance(agent(run.ground_truth()), defer_score=True)
    assert run.keeper.metrics().sim_time == before  # not scored yet
    run.score_pending()
    assert run.keeper.metrics().sim_time > before
    run.score_pending()  # idempotent
    assert run.keeper.metrics().sim_time == pytest.approx(before + 0.05)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", ["static_obstacle", "junction_pedestrians"])
def test_stepping_the_npcs_before_scoring_changes_no_score(name):
    """The service steps the NPCs before scoring a frame the pipeline will hold (`World.prestep`): the
    scoring reads the published frame, not the world, so every frame and score stays the same."""
    scenario = load_scenario(f"{SCENARIO_DIR}/{name}.yaml")
    plain, early = SimRun(scenario, 1), SimRun(scenario, 1)
    agent_plain, agent_early = _agent(plain), _agent(early)
    for k in range(TICKS):
        plain.score_pending()
        if k % 2:
            early.prestep()  # before scoring, as on a held frame
        early.score_pending()
        if k % 2 == 0:
            early.prestep()  # after, as on a planned one
        assert _strip(early.keeper.metrics()) == _strip(plain.keeper.metrics())  # both frames scored here
        assert early.finished == plain.finished
        if plain.finished:
            break
        cmd = agent_plain(plain.ground_truth())
        assert msgspec.to_builtins(agent_early(early.ground_truth())) == msgspec.to_builtins(cmd)
        plain.advance(cmd, defer_score=True)
        early.advance(cmd, defer_score=True)
        assert msgspec.msgpack.encode(early.ground_truth()) == msgspec.msgpack.encode(plain.ground_truth())
    assert plain.keeper.metrics().sim_time > 5.0, "long enough to mean something"


@pytest.mark.timeout(180)
def test_a_held_frame_scored_at_the_next_frames_wait_changes_no_score():
    """The service leaves a held frame unscored until the next frame's wait (two frames scored then):
    every score, and where the route ends, stay those of scoring each frame as it comes."""
    scenario = load_scenario(f"{SCENARIO_DIR}/red_light_runner.yaml")
    each, paired = SimRun(scenario, 1), SimRun(scenario, 1)
    agent_each, agent_paired = _agent(each), _agent(paired)
    limit = int(scenario.timeout / 0.05) + 1
    ended_at = None
    for k in range(limit):
        held = k % 2 == 1
        if held:
            paired.prestep()
        else:
            paired.score_pending()
            assert _strip(paired.keeper.metrics()) == _strip(each.keeper.metrics())
            if paired.finished:
                break
        if each.finished and ended_at is None:
            ended_at = k
        cmd = agent_each(each.ground_truth())
        assert msgspec.to_builtins(agent_paired(paired.ground_truth())) == msgspec.to_builtins(cmd)
        each.advance(cmd)
        paired.advance(cmd, defer_score=True)
    assert paired.finished, "the route must end for the comparison to cover its end"
    assert ended_at is None or k - ended_at <= 1  # the end is seen at most one frame late
    final_each, final_paired = _strip(each.metrics()), _strip(paired.metrics())
    assert final_paired == final_each
    assert final_each["route_completion"] > 50.0
