"""paas.runner.report: the end-of-run summary read back from a real MCAP recording."""

from __future__ import annotations

from pathlib import Path

import msgspec

from paas import bus
from paas.runner import report
from paas.runner.supervisor import Restart
from schemas import keys
from schemas.planner import Obstacle, Prediction, Trajectory
from schemas.session import AgentCommand, Tick
from services.planner.scenarios import straight_request
from services.recorder.core import McapRecorder


def _command(tick: int, *, status="ok", source="planner", note="", hold_ticks=0) -> AgentCommand:
    t = Trajectory(t=[0.0], x=[0.0], y=[0.0], yaw=[0.0], v=[0.0], a=[0.0], kappa=[0.0])
    return AgentCommand(
        session="s1",
        tick=tick,
        stamp=tick * 0.05,
        trajectory=t,
        status=status,
        source=source,
        note=note,
        hold_ticks=hold_ticks,
    )


def test_summary_counts_channels_planner_commands_and_safe_stops(tmp_path: Path):
    path = tmp_path / "rec.mcap"
    sid = "s1"
    with McapRecorder(path) as rec:
        for k in range(10):
            rec.write(keys.session_clock(sid), bus.encode(Tick(session=sid, tick=k, stamp=k * 0.05)), 1_000 + k)
        for k in range(6):
            rec.write(keys.session_agent_trajectory(sid), bus.encode(_command(k)), 2_000 + k)
        rec.write(keys.session_agent_trajectory(sid), bus.encode(_command(6, status="fallback")), 3_000)
        for k in range(7, 10):
            note = "planner: PlannerUnavailable: no planner" if k < 9 else "stale_inputs: ground truth is 0.6 s old"
            cmd = _command(k, status="fallback", source="pipeline", note=note)
            rec.write(keys.session_agent_trajectory(sid), bus.encode(cmd), 4_000 + k)
        pred = Prediction(probability=1.0, dt=0.1, x=[1.0], y=[0.0], yaw=[0.0])
        req = straight_request(request_id="a")
        obstacle = Obstacle(id="o", kind="vehicle", x=1.0, y=0.0, yaw=0.0, predictions=[pred])
        with_pred = msgspec.structs.replace(req, obstacles=[obstacle])
        rec.write(keys.session_planner_request(sid), bus.encode(req), 5_000)
        rec.write(keys.session_planner_request(sid), bus.encode(with_pred), 5_001)
        rec.write(keys.session_clock("other"), bus.encode(Tick(session="other", tick=0, stamp=0.0)), 6_000)
    s = report.read_recording(path, sid)
    assert s.channels == {"clock": 10, "agent/trajectory": 10, "planner/request": 2}, "other sessions left out"
    assert s.planned == 7, "planner trajectories and the planner's own fallback"
    assert s.safe_stops == 3
    assert s.commands[("fallback", "pipeline", "planner: PlannerUnavailable")] == 2
    assert s.commands[("fallback", "pipeline", "stale_inputs: ground truth is 0.6 s old")] == 1
    assert [p for _, p in s.request_log_times] == [False, True]
    assert [t for t, *_ in s.command_log_times][:2] == [2_000, 2_001]
    text = report.format_recording(s)
    assert "10: 7 from the planner (1 of them its own fallback), 3 braking safe stops" in text
    assert "2 x planner: PlannerUnavailable" in text
    assert (
        report.command_kind("fallback", "pipeline", "planner: PlannerTimeout: x")
        == "safe stop (planner: PlannerTimeout)"
    )
    assert report.command_kind("ok", "planner", "") == "planner ok"


def test_restarts_table():
    assert report.format_restarts([]) == "restarts: none"
    text = report.format_restarts([Restart("planner-2", -9, 3.0, 3.2, 5.5), Restart("router", 1, 9.0, 9.1)])
    assert "planner-2" in text and "2.50s" in text
    assert "never" in text, "a service not healthy again says so"


def test_frames_held_as_a_plan_announced_count_as_answered(tmp_path: Path):
    """In lockstep a plan's command announces the frames it is held for (hold_ticks) and the pipeline sends
    nothing for them: the summary counts a frame answered when it had a command or an announced hold."""
    from schemas.session import EgoTruth, GroundTruth

    path, sid = tmp_path / "rec.mcap", "s1"
    with McapRecorder(path) as rec:
        for k in range(7):
            gt = GroundTruth(session=sid, tick=k, stamp=0.05 * k, ego=EgoTruth(x=0.0, y=0.0, yaw=0.0, v=0.0))
            rec.write(keys.session_ground_truth(sid), bus.encode(gt), 1_000 + 10 * k)
        for k in (0, 2, 4):  # plans announcing one held frame each: frames 1, 3, 5
            rec.write(keys.session_agent_trajectory(sid), bus.encode(_command(k, hold_ticks=1)), 1_005 + 10 * k)
        # frame 6 unanswered
    s = report.read_recording(path, sid)
    assert (s.frames, s.answered, s.announced) == (7, 6, 3)
    assert "frames answered: 6 of 7 (3 by the hold a plan announced)" in report.format_recording(s)
