"""One scenario closed loop over real Zenoh: router, planner, pipeline and simulator as processes."""

from __future__ import annotations

import pytest

from paas.launcher import running_services
from paas.maps.towns import maps_dir
from services.simulator.evaluation import resolve, run_on_bus


@pytest.mark.contract
@pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}")
def test_red_light_scenario_over_zenoh_lockstep():
    ((path, scenario),) = resolve(["red_light_queue"])
    with running_services(planners=1) as stack:
        m = run_on_bus(stack.endpoint, path, scenario, 1, "planner", timeout=180.0)
    assert m.end == "completed", m
    assert m.route_completion == pytest.approx(100.0)
    assert m.infractions == []
    assert m.late_ticks == 0, "in lockstep every tick got the agent's answer"
    assert m.sim_time > 10.0 and m.wall_time > 0.0


@pytest.mark.contract
@pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}")
def test_simulator_without_agent_counts_late_ticks_and_finishes(tmp_path):
    import json
    import subprocess

    from tests.support.processes import child_env, paas_command

    with running_services(planners=0) as stack:
        results = tmp_path / "m.json"
        env = child_env({"PAAS_SIMULATOR_STARTUP_TIMEOUT_S": "0.5"})
        out = subprocess.run(
            paas_command(
                "simulator",
                "--scenario",
                "scenarios/jaywalker.yaml",
                "--session",
                "no-agent",
                "--connect",
                stack.endpoint,
                "--agent-deadline",
                "0.005",
                "--results",
                str(results),
            ),
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
    assert out.returncode == 0, out.stderr[-2000:]
    m = json.loads(results.read_text())
    assert m["end"] in ("timeout", "blocked") and m["route_completion"] < 5.0, "without an agent the ego brakes"
    assert m["late_ticks"] >= 0.9 * m["sim_time"] / 0.05, "every unanswered tick counted late"


@pytest.mark.contract
@pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}")
def test_real_time_mode_paces_on_the_wall_clock(tmp_path):
    import json
    import subprocess
    import time

    from paas.launcher import ServiceProcess
    from tests.support.processes import child_env, paas_command

    with running_services(planners=1) as stack:
        results = tmp_path / "m.json"
        pipe = ServiceProcess(
            "pipeline-rt", paas_command("pipeline", "--session", "rt", "--connect", stack.endpoint, "--speed-cap", "9")
        )
        try:
            t0 = time.perf_counter()
            out = subprocess.run(
                paas_command(
                    "simulator",
                    "--scenario",
                    "scenarios/jaywalker.yaml",
                    "--session",
                    "rt",
                    "--realtime",
                    "--connect",
                    stack.endpoint,
                    "--results",
                    str(results),
                ),
                capture_output=True,
                text=True,
                timeout=120,
                env=child_env({"PAAS_SIMULATOR_REALTIME_FACTOR": "8"}),
            )
            wall = time.perf_counter() - t0
        finally:
            pipe.stop()
    assert out.returncode == 0, out.stderr[-2000:]
    m = json.loads(results.read_text())
    assert m["end"] == "completed" and m["late_ticks"] == 0
    assert not [i for i in m["infractions"] if i["kind"].startswith("collision")]
    assert m["wall_time"] >= 0.9 * m["sim_time"] / 8.0, "ticks are paced on the wall clock, not faster"
    assert wall < 60.0
