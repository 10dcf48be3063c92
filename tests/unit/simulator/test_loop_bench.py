"""`paas bench loop`'s analysis: stage times per tick from a real MCAP recording (written here, known times)."""

from __future__ import annotations

import msgspec

from schemas import keys
from services.recorder.core import McapRecorder
from services.simulator.loop_bench import print_table, tick_timeline

SID = "loop-test"
MS = 1_000_000  # ns


def _write(path, events):
    enc = msgspec.msgpack.encode
    with McapRecorder(path) as rec:
        for t_ms, key, payload in events:
            rec.write(key, enc(payload), int(t_ms * MS))


def test_planned_and_held_ticks_are_timed_from_their_ground_truth(tmp_path):
    gt, est, pred = keys.session_ground_truth(SID), keys.session_ego_estimate(SID), keys.session_predictions(SID)
    req, rep, cmd = (
        keys.session_planner_request(SID),
        keys.session_planner_reply(SID),
        keys.session_agent_trajectory(SID),
    )
    events = []
    t = 1000.0
    for tick in range(8):
        events.append((t, gt, {"tick": tick}))
        events.append((t + 1.0, est, {"stamp": 0.0}))
        if tick % 2 == 0:  # planned: predictions at 3, request at 4, reply at 12 (compute 7), command at 12.5
            events += [(t + 3.0, pred, {}), (t + 4.0, req, {"pad": "x" * 900})]
            events += [(t + 12.0, rep, {"stats": {"compute_ms": 7.0}}), (t + 12.5, cmd, {})]
            t += 15.0
        else:  # held: the command at 0.5, the next tick at 3
            events.append((t + 0.5, cmd, {}))
            t += 3.0
    path = tmp_path / "loop.mcap"
    _write(path, events)
    out = tick_timeline(path, SID)
    assert out["ticks"] == 6  # first and last dropped
    planned, held = out["planned"], out["held"]
    assert planned["ticks"] == 3 and held["ticks"] == 3
    assert planned["predictions"]["p50_ms"] == 3.0 and planned["request"]["p50_ms"] == 4.0
    assert planned["reply"]["p50_ms"] == 12.0 and planned["command"]["p50_ms"] == 12.5
    assert planned["next_tick"]["p50_ms"] == 15.0 and held["next_tick"]["p50_ms"] == 3.0
    assert held["command"]["p50_ms"] == 0.5 and "request" not in held and held["estimate"]["p50_ms"] == 1.0
    assert out["planner_compute_p50_ms"] == 7.0 and out["request_kb_p50"] == 0.9
    print_table("loop", out)
