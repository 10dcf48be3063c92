"""The frames the pipeline holds, from its commands (services/planner/pipeline/held.py), as the prediction service
and the simulator read them."""

from __future__ import annotations

from schemas.planner import Trajectory
from schemas.session import AgentCommand, EgoTruth, GroundTruth
from services.planner.pipeline.held import HeldFrames

TRAJ = Trajectory(t=[0.0], x=[0.0], y=[0.0], yaw=[0.0], v=[0.0], a=[0.0], kappa=[0.0])


def _frame(tick: int) -> GroundTruth:
    return GroundTruth(session="s", tick=tick, stamp=0.05 * tick, ego=EgoTruth(x=0.0, y=0.0, yaw=0.0, v=0.0))


def _command(tick: int, status: str = "ok", note: str = "") -> AgentCommand:
    return AgentCommand(session="s", tick=tick, stamp=0.05 * tick, trajectory=TRAJ, status=status, note=note)


def test_only_the_frame_after_a_fresh_plan_is_skipped():
    held = HeldFrames()
    assert not held.held(_frame(0))  # no command known: predict
    held.on_command(_command(0))  # fresh plan at tick 0
    assert held.held(_frame(1))  # the pipeline holds tick 1
    held.on_command(_command(1, note="held until the next replan"))
    assert not held.held(_frame(2))  # tick 2 is planned
    held.on_command(_command(2, status="fallback", note="planner fallback"))
    assert not held.held(_frame(3))  # after a fallback the pipeline replans at once
    held.on_command(_command(3, status="fallback", note="localization: not converged"))
    assert not held.held(_frame(4))
    assert not held.held(_frame(9))  # the previous tick's command unknown (late): predict
    assert held.skipped == 1


def test_turns_itself_off_when_the_pipeline_plans_every_frame():
    held = HeldFrames()
    held.on_command(_command(0))
    assert held.on_command(_command(1))  # planned right after a plan: a replan period of one tick
    assert not held.held(_frame(2)) and not held.will_hold(2)
    assert not held.enabled


def test_disabled():
    held = HeldFrames(enabled=False)
    held.on_command(_command(0))
    assert not held.held(_frame(1))


def test_a_plan_announcing_its_holds_covers_those_frames():
    """AgentCommand.hold_ticks: the frames a fresh plan says it is held for (any replan period); the pipeline
    sends nothing for them, so they are known held without their own commands."""
    held = HeldFrames()
    plan = _command(10)
    plan.hold_ticks = 2
    held.on_command(plan)
    assert held.will_hold(11) and held.will_hold(12)
    assert not held.will_hold(13)  # planned again
    held.on_command(_command(13, status="fallback", note="planner fallback"))
    assert not held.will_hold(14)
