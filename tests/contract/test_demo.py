"""`paas demo` (the README's main job) runs end to end with real processes and prints planner answers."""

from __future__ import annotations

import subprocess

import pytest

from tests.support.processes import child_env, paas_command


@pytest.mark.contract
def test_demo_runs_and_shows_planner_answers():
    out = subprocess.run(paas_command("demo"), capture_output=True, text=True, timeout=240, env=child_env())
    assert out.returncode == 0, out.stderr[-3000:]
    text = out.stdout
    assert text.count("status ok") >= 4, text
    assert "status fallback, mode emergency_stop" in text, "the boxed-in scene falls back"
    assert "mode following" in text and "served by" in text
    assert "70 cycles, 70 ok" in text, "the closed loop over Zenoh was answered every cycle"
    assert "completed: route completion 100.0 %" in text, "the closed-loop scenario completed its route"
    rec = next(line for line in text.splitlines() if "recording:" in line)
    assert ".mcap" in rec and "ground_truth" in rec and "agent/trajectory" in rec, rec
    assert "all services stopped cleanly" in text
