"""One scenario closed loop over real Zenoh: router, planner, pipeline and simulator as processes."""

from __future__ import annotations

import pytest

from paas.launcher import running_services
from services.simulator.evaluation import resolve, run_on_bus
from services.simulator.world.network import maps_dir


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
