"""World stepping: determinism, ground truth and route export, commands, step-time smoke check."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from schemas.planner import Trajectory
from schemas.session import AgentCommand, GroundTruth, Route
from services.simulator.world.bench import BUDGET_MS, bench_step
from services.simulator.world.scenario import load_scenario
from services.simulator.world.world import World


def _run_bytes(name: str, seed: int, ticks: int, follow, *, prestep: bool = False) -> list[bytes]:
    world = World.from_scenario(load_scenario(name), seed=seed)
    enc = msgspec.msgpack.Encoder()
    out = [enc.encode(world.ground_truth("det"))]
    for k in range(ticks):
        command = follow(world, 8.0) if k % 2 == 0 else None
        if prestep:  # as the lockstep service does while it waits for the agent's answer
            world.prestep(0.05)
            world.prestep(0.05)  # idempotent
        world.step(0.05, command=command)
        out.append(enc.encode(world.ground_truth("det")))
    return out


def test_same_seed_gives_bit_identical_ground_truth_and_another_seed_differs(town, follow):
    town("Town10HD")
    a = _run_bytes("junction_pedestrians", 11, 200, follow)
    b = _run_bytes("junction_pedestrians", 11, 200, follow)
    assert a == b
    c = _run_bytes("junction_pedestrians", 12, 200, follow)
    assert a[0] != c[0] and sum(x != y for x, y in zip(a, c, strict=True)) > 150


def test_prestep_then_step_is_bit_identical_to_one_step(town, follow):
    """The NPCs' and pedestrians' step taken before the command arrives changes nothing (triggers included)."""
    town("Town10HD")
    for name in ("junction_pedestrians", "pedestrian_behind_parked_car"):
        assert _run_bytes(name, 3, 240, follow, prestep=True) == _run_bytes(name, 3, 240, follow), name
    world = World.from_scenario(load_scenario("junction_pedestrians"), seed=3)
    world.prestep(0.05)
    with pytest.raises(ValueError, match="time steps differ"):
        world.step(0.1)


def test_ground_truth_and_route_follow_the_wire_contract(town, follow):
    town("Town01")
    world = World.from_scenario(load_scenario("red_light_queue"), session="s7")
    gt = world.ground_truth("s7")
    assert gt.tick == 0 and gt.stamp == 0.0 and gt.session == "s7"
    sc = world.scenario
    assert math.isclose(gt.ego.x, sc.start.x, abs_tol=1e-9) and math.isclose(gt.ego.y, sc.start.y, abs_tol=1e-9)
    assert {a.kind for a in gt.actors} == {"vehicle", "pedestrian"}
    assert "lead" in {a.id for a in gt.actors}
    assert len(gt.traffic_lights) == 36 and gt.traffic_lights[0].stop_x
    for _ in range(3):
        world.step(command=follow(world, 8.0))
    gt = world.ground_truth("s7")
    assert gt.tick == 3 and math.isclose(gt.stamp, 0.15)
    decoded = msgspec.msgpack.decode(msgspec.msgpack.encode(gt), type=GroundTruth)
    assert decoded == gt
    route = world.route
    assert isinstance(route, Route) and route.session == "s7" and route.town == "Town01"
    assert math.isclose(route.length, world.map_route.length)
    assert route.lanes[0] == "1:0:1" and route.lanes[-1].startswith("0:0:")
    pts = np.column_stack((route.x, route.y))
    assert np.max(np.hypot(*np.diff(pts, axis=0).T)) <= 0.5 + 1e-9
    assert msgspec.msgpack.decode(msgspec.msgpack.encode(route), type=Route) == route


def test_the_ego_follows_commands_and_brakes_on_error_or_silence(town):
    town("Town02")
    world = World.from_scenario(load_scenario("static_obstacle"))
    mr = world.map_route
    t = np.arange(0.0, 4.0001, 0.1)
    s = 6.0 * t
    traj = Trajectory(
        t=t.tolist(),
        x=np.interp(s, mr.s, mr.x).tolist(),
        y=np.interp(s, mr.s, mr.y).tolist(),
        yaw=np.interp(s, mr.s, mr.heading).tolist(),
        v=[6.0] * len(t),
        a=[0.0] * len(t),
        kappa=[0.0] * len(t),
    )
    world.ego.state.v = 6.0
    world.step(command=AgentCommand(session="x", tick=0, stamp=0.0, trajectory=traj))
    for _ in range(39):
        world.step()
    gt = world.ground_truth()
    assert abs(gt.ego.v - 6.0) < 0.1
    assert abs(math.hypot(gt.ego.x - np.interp(12.0, mr.s, mr.x), gt.ego.y - np.interp(12.0, mr.s, mr.y))) < 0.3
    world.step(command=AgentCommand(session="x", tick=40, stamp=2.0, trajectory=traj, status="error"))
    for _ in range(60):
        world.step()
    assert world.ego.state.v == 0.0


def test_step_time_smoke_check(town):
    town("Town10HD")
    result = bench_step(50, 50, steps=80, warmup=20)
    assert result["vehicles"] == 50 and result["pedestrians"] == 50
    assert result["step_ms_mean"] > 0 and result["ground_truth_ms_mean"] > 0
    # The budget is 2 ms on the 2-core dev machine; allow a loaded CI runner 3x.
    assert result["step_ms_mean"] < 3 * BUDGET_MS, result
