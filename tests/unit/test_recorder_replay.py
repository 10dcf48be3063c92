"""The pure part of `paas replay`: re-keying, payload session rewrite, timing, reply comparison."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from paas import bus
from schemas import keys
from schemas.planner import PlanReply, Trajectory
from schemas.session import Tick
from services.recorder.core import McapRecorder
from services.recorder.replay_core import (
    Recorded,
    ReplanReport,
    compare_replies,
    load,
    retarget,
    retarget_key,
    retarget_payload,
    schedule,
)


def test_retarget_key_moves_session_keys_only() -> None:
    assert retarget_key(keys.session_planner_reply("old"), "new") == keys.session_planner_reply("new")
    assert retarget_key(keys.session_clock("a.b-c"), "z") == keys.session_clock("z")
    assert retarget_key(keys.PLANNER_PLAN, "new") == keys.PLANNER_PLAN


def test_retarget_payload_rewrites_only_the_matching_session_field() -> None:
    tick = bus.encode(Tick(session="old", tick=4, stamp=0.2))
    doc = msgpack.unpackb(retarget_payload(tick, "old", "new"))
    assert doc["session"] == "new" and doc["tick"] == 4 and doc["stamp"] == 0.2
    assert bus.decode(retarget_payload(tick, "old", "new"), Tick).session == "new"
    other = bus.encode(Tick(session="else", tick=1, stamp=0.0))
    assert retarget_payload(other, "old", "new") == other
    assert retarget_payload(b"\xc1", "old", "new") == b"\xc1"  # not msgpack: unchanged
    moved = retarget(Recorded(keys.session_clock("old"), tick, 5), "new")
    assert moved.key == keys.session_clock("new") and moved.log_time_ns == 5


def test_schedule_scales_recorded_gaps() -> None:
    msgs = [Recorded("k", b"", t) for t in (1_000_000_000, 1_500_000_000, 3_000_000_000)]
    np.testing.assert_allclose(schedule(msgs, 1.0), [0.0, 0.5, 2.0])
    np.testing.assert_allclose(schedule(msgs, 2.0), [0.0, 0.25, 1.0])
    np.testing.assert_array_equal(schedule(msgs, math.inf), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        schedule(msgs, 0.0)


def test_load_orders_by_log_time_and_filters(tmp_path) -> None:
    path = tmp_path / "r.mcap"
    with McapRecorder(path) as rec:
        rec.write(keys.session_clock("s"), bus.encode(Tick(session="s", tick=1, stamp=0.05)), 20)
        rec.write(keys.session_metrics("s"), b"\x80", 10)
        rec.write(keys.session_clock("s"), bus.encode(Tick(session="s", tick=0, stamp=0.0)), 5)
    assert [m.log_time_ns for m in load(path)] == [5, 10, 20]
    assert [m.log_time_ns for m in load(path, lambda k: k == keys.session_clock("s"))] == [5, 20]


def _reply(x: list[float], v: list[float], mode: str = "velocity_keeping", total: float = 1.0) -> PlanReply:
    n = len(x)
    t = Trajectory(t=[0.1 * i for i in range(n)], x=x, y=[0.0] * n, yaw=[0.0] * n, v=v, a=[0.0] * n, kappa=[0.0] * n)
    return PlanReply(request_id="r", mode=mode, trajectory=t, cost={"total": total})


def test_identical_replies_do_not_differ() -> None:
    a = _reply([0.0, 1.0, 2.0], [5.0, 5.0, 5.0])
    d = compare_replies(a, _reply([0.0, 1.0, 2.0], [5.0, 5.0, 5.0]))
    assert not d.differs(1e-6) and d.max_position_m == 0.0 and d.cost_delta == 0.0


def test_position_speed_mode_and_length_changes_are_measured() -> None:
    a = _reply([0.0, 1.0, 2.0], [5.0, 5.0, 5.0])
    d = compare_replies(a, _reply([0.0, 1.3, 2.0], [5.0, 4.0, 5.0], total=1.5))
    assert d.max_position_m == pytest.approx(0.3) and d.max_speed_ms == pytest.approx(1.0)
    assert d.differs(1e-6) and not d.differs(0.5) and d.cost_delta == pytest.approx(0.5)
    assert compare_replies(a, _reply([0.0, 1.0, 2.0], [5.0] * 3, mode="stopping")).differs(1.0)
    assert compare_replies(a, _reply([0.0, 1.0], [5.0] * 2)).samples_changed
    no_traj = PlanReply(request_id="r", status="error")
    d = compare_replies(a, no_traj)
    assert d.status_changed and d.samples_changed and math.isnan(d.max_position_m)


def test_report_counts_and_keeps_the_worst() -> None:
    report = ReplanReport(requests=3, tol_m=0.01)
    a = _reply([0.0, 1.0], [5.0, 5.0])
    report.add(compare_replies(a, _reply([0.0, 1.0], [5.0, 5.0])))
    report.add(compare_replies(a, _reply([0.0, 1.5], [5.0, 5.0])))
    assert (report.replied, report.differing) == (2, 1)
    assert report.max_position_m == pytest.approx(0.5)
    assert "1 differ" in report.text()
