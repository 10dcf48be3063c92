"""Scenario files: every file loads and runs; malformed files fail naming file, key path and line."""

from __future__ import annotations

import math
import re

import msgspec
import pytest

from paas.maps import DRIVABLE_LANE_TYPES
from paas.maps.towns import town_path
from services.simulator.world.scenario import ScenarioError, load_scenario, parse_scenario, scenario_files
from services.simulator.world.world import World

FILES = scenario_files()


def test_there_are_at_least_twelve_scenarios_over_the_towns():
    assert len(FILES) >= 12
    towns = {load_scenario(p).town for p in FILES}
    assert {"Town01", "Town02", "Town04", "Town06", "Town07", "Town10HD"} <= towns


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_scenario_loads_plans_and_runs_5_s_with_the_ego_braking(path, town):
    sc = load_scenario(path)
    assert sc.name == path.stem
    assert len(sc.seeds) >= 3
    town(sc.town)
    world = World.from_scenario(sc)
    assert world.map_route.length > 20.0
    route = world.route
    assert len(route.x) == len(route.y) == len(route.lanes) == len(route.width) == len(route.speed_limit)
    assert all(route.lanes) and all(math.isfinite(v) for v in route.speed_limit)
    rm, net, tr = world.roadmap, world.net, world.traffic
    for i, actor in enumerate(sc.vehicles):
        lane = int(tr.lane[i])
        if actor.route_s is not None:
            assert lane in set(world.route_lanes.tolist()), f"{actor.id} is not on the ego's route"
        else:
            m = rm.nearest_lane(
                actor.at.x, actor.at.y, actor.at.yaw, types=DRIVABLE_LANE_TYPES, max_heading_error=math.pi / 3
            )
            assert net.index[m.key] == lane and m.offset < 0.5 * float(rm.lanes[m.key].width[m.index])
        assert abs(tr.d_static[i] - actor.offset) < 1.0
    for i, actor in enumerate(sc.pedestrians):
        if actor.behaviour == "walk":
            assert world.peds.mode[i] == 0
        else:
            assert len(world.peds.path[i]) >= 1 or world.peds.mode[i] == 1
    encoder = msgspec.msgpack.Encoder()
    for _ in range(100):
        world.step(0.05)  # no agent answer: the ego brakes
    gt = world.ground_truth("s1")
    assert gt.tick == 100 and abs(gt.stamp - 5.0) < 1e-9
    assert len(gt.actors) == tr.n + world.peds.n
    assert encoder.encode(gt)
    if sc.start_speed == 0.0:
        assert gt.ego.v == 0.0


def _error(text: str, tmp_path) -> str:
    path = tmp_path / "broken.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    return str(info.value)


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


@pytest.mark.parametrize(
    ("extra", "key", "needle", "message"),
    [
        ("timeout: -5\n", "timeout", "timeout:", "must be > 0"),
        ("speed_cap: fast\n", "speed_cap", "speed_cap:", "expected a number"),
        ("traffic:\n  vehicles: 3\n  pedestrain: 4\n", "traffic.pedestrain", "pedestrain", "unknown key"),
        ("traffic: {vehicles: 2.5}\n", "traffic.vehicles", "traffic:", "expected an integer"),
        (
            "actors:\n  - {id: a, type: vehicle, route_s: 10}\n  - id: b\n    type: vehicle\n    behaviour: flying\n    route_s: 20\n",
            "actors[1].behaviour",
            "flying",
            "must be one of",
        ),
        (
            "actors:\n  - id: a\n    type: vehicle\n    route_s: 10\n    trigger: {time: 1, ego_within: 5}\n",
            "actors[0].trigger",
            "trigger:",
            "exactly one of time, ego_within",
        ),
        (
            "actors:\n  - {id: a, type: vehicle, route_s: 10}\n  - {id: a, type: vehicle, route_s: 30}\n",
            "actors[1].id",
            "route_s: 30",
            "duplicate actor id",
        ),
        ("lights:\n  - {at: {x: 1, y: 2}, start: purple}\n", "lights[0].start", "purple", "must be one of"),
        ("seeds: [1, 1, 2]\n", "seeds", "seeds: [1, 1, 2]", "distinct"),
    ],
)
def test_malformed_values_name_file_key_and_line(tmp_path, scenario_text, extra, key, needle, message):
    base = scenario_text()
    if extra.startswith("seeds:"):
        base = base.replace("seeds: [1, 2, 3]\n", "")
    text = base + extra
    msg = _error(text, tmp_path)
    line = _line_of(text, needle)
    assert msg.startswith(f"{tmp_path / 'broken.yaml'}:{line}: {key}: "), msg
    assert message in msg


def test_missing_required_key_and_syntax_error_name_the_line(tmp_path, scenario_text):
    text = scenario_text().replace("town: Town01\n", "")
    msg = _error(text, tmp_path)
    assert re.match(rf"^{re.escape(str(tmp_path / 'broken.yaml'))}:1: town: required key is missing", msg), msg
    broken = scenario_text("actors:\n  - {id: a, type: vehicle\n")
    msg = _error(broken, tmp_path)
    assert "YAML syntax error" in msg and re.match(rf"^{re.escape(str(tmp_path / 'broken.yaml'))}:\d+: ", msg)
    assert int(msg.split(":")[1]) >= _line_of(broken, "actors:")


def test_hidden_behind_must_name_a_parked_vehicle(scenario_text):
    text = scenario_text(
        "actors:\n  - {id: car, type: vehicle, route_s: 20}\n  - {id: kid, type: pedestrian, behaviour: cross, hidden_behind: car}\n"
    )
    with pytest.raises(
        ScenarioError, match=r"sample\.yaml:\d+: actors\[1\]\.hidden_behind: 'car' is not a parked vehicle"
    ):
        parse_scenario(text, "sample.yaml")


def test_errors_found_against_the_map_point_at_the_key(scenario_text, town):
    if not town_path("Town01").is_file():
        pytest.skip("Town01 missing")
    text = scenario_text("actors:\n  - id: lost\n    type: vehicle\n    at: {x: 0.0, y: 0.0, yaw: 0.0}\n")
    sc = parse_scenario(text, "sample.yaml")
    with pytest.raises(ScenarioError, match=r"^sample\.yaml:10: actors\[0\]\.at: "):
        World.from_scenario(sc)


def test_valid_document_round_trips_into_the_model(scenario_text):
    text = scenario_text(
        """\
        speed_cap: 9.5
        timeout: 40
        traffic: {vehicles: 3, pedestrians: 4, around: {x: 1, y: 2}, radius: 50, crossing_probability: 0.5}
        lights:
          - {signal: "360", start: red, elapsed: 1.5, green: 12, hold: true}
        actors:
          - {id: lead, type: vehicle, behaviour: hard_brake, route_s: 25, speed: 8, trigger: {time: 3}, decel: 7}
          - {id: kid, type: pedestrian, behaviour: cross, at: {x: 1, y: 2}, to: {x: 3, y: 4},
             trigger: {ego_within: 10, point: {x: 5, y: 6}}}
        """
    )
    sc = parse_scenario(text, "sample.yaml")
    assert sc.seeds == (1, 2, 3) and sc.speed_cap == 9.5 and sc.timeout == 40.0
    assert sc.traffic.vehicles == 3 and sc.traffic.around.x == 1.0 and sc.traffic.crossing_probability == 0.5
    assert sc.lights[0].signal == "360" and sc.lights[0].start == "red" and sc.lights[0].hold
    lead = sc.vehicles[0]
    assert lead.behaviour == "hard_brake" and lead.trigger.time == 3.0 and lead.decel == 7.0
    kid = sc.pedestrians[0]
    assert kid.to.y == 4.0 and kid.trigger.ego_within == 10.0 and kid.trigger.point.x == 5.0
    line = _line_of(text, "trigger: {ego_within")
    assert sc.where("actors[1].trigger.point") == f"sample.yaml:{line}: actors[1].trigger.point"
