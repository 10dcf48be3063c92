"""paas.runner.compose: compose.yaml -> local process plan (interpolation, order, rewrites, back-off)."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
import yaml

from paas.runner import compose as rc
from tests.support.deployment import COMPOSE_START_ORDER

REPO = Path(__file__).resolve().parents[2]


def ports():
    counter = itertools.count(40001)
    return lambda: next(counter)


# ------------------------------------------------------------------ interpolation


@pytest.mark.parametrize(
    ("text", "env", "expected"),
    [
        ("${A}", {"A": "x"}, "x"),
        ("$A/b", {"A": "x"}, "x/b"),
        ("${A}", {}, ""),
        ("${A:-d}", {}, "d"),
        ("${A:-d}", {"A": ""}, "d"),
        ("${A-d}", {"A": ""}, ""),
        ("${A-d}", {}, "d"),
        ("${A:+alt}", {"A": "x"}, "alt"),
        ("${A:+alt}", {"A": ""}, ""),
        ("${A+alt}", {"A": ""}, "alt"),
        ("$$A and $${A}", {"A": "x"}, "$A and ${A}"),
        ("scenarios/${S:-red_light_queue}.yaml", {"S": "cut_in"}, "scenarios/cut_in.yaml"),
        ("no vars", {}, "no vars"),
    ],
)
def test_interpolation_follows_the_compose_spec(text, env, expected):
    assert rc.interpolate(text, env) == expected


def test_required_variables_fail_with_their_message():
    with pytest.raises(rc.ComposeError, match="B is required: set B"):
        rc.interpolate("${B:?set B}", {}, "where")
    assert rc.interpolate("${B?x}", {"B": ""}) == ""
    with pytest.raises(rc.ComposeError, match="malformed"):
        rc.interpolate("${A:-${B}}", {})


def test_durations():
    assert rc.duration("10s") == 10.0
    assert rc.duration("1m30s") == 90.0
    assert rc.duration("500ms") == 0.5
    assert rc.duration(3) == 3.0
    with pytest.raises(rc.ComposeError):
        rc.duration("ten seconds")


# ------------------------------------------------------------------ restart policy and back-off


def test_restart_policies():
    assert not rc.RestartPolicy.parse("no").restarts(-9, 0)
    assert not rc.RestartPolicy.parse(None).restarts(1, 0)
    assert rc.RestartPolicy.parse("always").restarts(0, 100)
    assert rc.RestartPolicy.parse("unless-stopped").restarts(0, 0)
    on_failure = rc.RestartPolicy.parse("on-failure")
    assert on_failure.restarts(1, 5) and on_failure.restarts(-9, 0) and not on_failure.restarts(0, 0)
    limited = rc.RestartPolicy.parse("on-failure:2")
    assert limited.restarts(1, 1) and not limited.restarts(1, 2)
    for bad in ("sometimes", "always:3", "on-failure:x"):
        with pytest.raises(rc.ComposeError):
            rc.RestartPolicy.parse(bad)


def test_back_off_doubles_from_100_ms_up_to_the_cap():
    delays = [rc.restart_delay(n) for n in range(1, 10)]
    assert delays[:4] == pytest.approx([0.1, 0.2, 0.4, 0.8])
    assert all(b == pytest.approx(min(2 * a, 10.0)) for a, b in itertools.pairwise(delays))
    assert max(delays) == 10.0
    assert rc.restart_delay(0) == 0.0
    assert rc.restart_delay(10_000) == 10.0, "no overflow for long crash loops"
    assert rc.restart_delay(3, base=1.0, cap=3.0) == 3.0


# ------------------------------------------------------------------ start order


def test_start_order_puts_dependencies_first_and_keeps_file_order():
    deps = {"a": ["c"], "b": [], "c": ["b"], "d": ["a", "b"]}
    order = rc.start_order(deps)
    assert order == ["b", "c", "a", "d"]
    for name, ds in deps.items():
        assert all(order.index(d) < order.index(name) for d in ds)


def test_start_order_names_the_cycle():
    with pytest.raises(rc.ComposeError, match="a -> b -> c -> a"):
        rc.start_order({"a": ["b"], "b": ["c"], "c": ["a"]})


# ------------------------------------------------------------------ plans

DOC = """
x-base: &base
  image: paas:latest
  restart: unless-stopped
services:
  router:
    <<: *base
    command: ["paas", "router", "--listen", "tcp/0.0.0.0:7447"]
    healthcheck: {test: ["CMD", "paas", "health", "router", "--connect", "tcp/127.0.0.1:7447"]}
  planner:
    <<: *base
    command: paas planner --connect tcp/router:7447
    environment: [PAAS_PLANNER_LOG_LEVEL=debug, PASSED_THROUGH, NOT_SET_ANYWHERE]
    depends_on: {router: {condition: service_healthy}}
    healthcheck: {test: ["CMD-SHELL", "paas health planner --local --connect tcp/router:7447"]}
  recorder:
    <<: *base
    command: ["paas", "record", "/data/${SESSION:-demo}.mcap", "--connect", "tcp/router:7447", "--x=/data/y"]
    volumes: ["./out:/data", "named:/cache"]
    restart: "no"
    stop_grace_period: 3s
    depends_on: [router]
    healthcheck: {test: ["CMD", "paas", "health", "recorder"]}
  other:
    command: ["paas", "planner", "--connect", "tcp/elsewhere.example:7447"]
"""


def services(env=None, doc=DOC):
    return rc.parse(yaml.safe_load(doc), env or {}, base=Path("/proj"))


def test_plan_rewrites_endpoints_to_one_loopback_port_per_listener():
    plan = rc.plan(services({"PASSED_THROUGH": "yes"}), free_port=ports())
    by = {r.id: r for r in plan.replicas}
    assert by["router"].argv == ["paas", "router", "--listen", "tcp/127.0.0.1:40001"]
    assert by["planner"].argv == ["paas", "planner", "--connect", "tcp/127.0.0.1:40001"]
    assert plan.endpoint == "tcp/127.0.0.1:40001"
    assert plan.ports == {("router", 7447): 40001}
    assert by["other"].argv[-1] == "tcp/elsewhere.example:7447", "unknown hosts stay as written"


def test_plan_environment_health_restart_and_volumes():
    plan = rc.plan(services({"PASSED_THROUGH": "yes", "SESSION": "s7"}), free_port=ports())
    by = {r.id: r for r in plan.replicas}
    assert by["planner"].environment == {"PAAS_PLANNER_LOG_LEVEL": "debug", "PASSED_THROUGH": "yes"}
    assert by["planner"].health == "planner" and by["router"].health == "router"
    assert by["other"].health is None
    assert by["recorder"].argv[2] == "/proj/out/s7.mcap", "container path -> host folder of the bind mount"
    assert by["recorder"].argv[-1] == "--x=/proj/out/y"
    assert plan.folders == [Path("/proj/out")], "named volumes are not host folders"
    assert by["recorder"].restart == rc.RestartPolicy("no") and by["recorder"].stop_grace == 3.0
    assert by["recorder"].depends_on == {"router": "service_started"}
    assert by["planner"].restart.mode == "unless-stopped"


def test_scale_and_selection():
    plan = rc.plan(services(), wanted=["planner"], scale={"planner": 3}, free_port=ports())
    assert [r.id for r in plan.replicas] == ["router", "planner-1", "planner-2", "planner-3"]
    assert {r.argv[-1] for r in plan.of("planner")} == {"tcp/127.0.0.1:40001"}, "replicas share the router"
    with pytest.raises(rc.ComposeError, match="no service 'nope'"):
        rc.plan(services(), wanted=["nope"], free_port=ports())
    with pytest.raises(rc.ComposeError, match="--scale nope"):
        rc.plan(services(), scale={"nope": 2}, free_port=ports())


def test_replica_option_lookup():
    r = rc.plan(services(), free_port=ports()).of("recorder")[0]
    assert r.option("--connect") == "tcp/127.0.0.1:40001"
    assert r.option("--x") == "/proj/out/y"
    assert r.option("--missing") is None


@pytest.mark.parametrize(
    ("snippet", "message"),
    [
        ("services: {a: {command: [python, x.py]}}", "must start with `paas"),
        ("services: {a: {image: x}}", "command: missing"),
        ("services: {a: {command: [paas, planner], depends_on: [b]}}", "unknown service 'b'"),
        (
            "services: {a: {command: [paas, planner], depends_on: {b: {condition: service_ok}}}, b: {command: [paas, router]}}",
            "condition 'service_ok'",
        ),
        ("nothing: here", "no `services:` map"),
    ],
)
def test_invalid_files_fail_clearly(snippet, message):
    with pytest.raises(rc.ComposeError, match=message):
        rc.parse(yaml.safe_load(snippet), {}, base=Path("/p"))


def test_the_project_compose_file_plans_every_service():
    env = {"PAAS_SESSION": "t1", "PAAS_OUT": "/tmp/paas-out"}
    plan = rc.plan(rc.load(REPO / "compose.yaml", env), free_port=ports())
    assert plan.services() == COMPOSE_START_ORDER
    sim = plan.of("simulator")[0]
    assert sim.option("--session") == "t1"
    assert sim.option("--results") == "/tmp/paas-out/t1.results.json"
    assert sim.option("--scenario") == "scenarios/red_light_queue.yaml"
    assert plan.of("recorder")[0].argv[2] == "/tmp/paas-out/t1.mcap"
    maps = Path(sim.environment["PAAS_MAPS_DIR"])
    assert maps == (REPO / ".." / "shared" / "maps" / "carla").resolve(), "the read-only maps mount, on the host"
    assert plan.folders == [Path("/tmp/paas-out")], "only writable mounts are created"
    assert all(r.option("--connect") == plan.endpoint for r in plan.replicas if r.name != "router")
    assert all(r.health == r.name for r in plan.replicas if r.name != "recorder") and plan.of("recorder")[0].health


def test_the_router_and_planner_cpus_reach_their_processes_as_paas_cpus():
    base = {"PAAS_SESSION": "t1", "PAAS_OUT": "/tmp/paas-out"}
    free = rc.plan(rc.load(REPO / "compose.yaml", base), free_port=ports())
    assert free.of("router")[0].environment["PAAS_CPUS"] == ""  # empty: the scheduler's choice
    assert free.of("planner")[0].environment["PAAS_CPUS"] == ""
    env = {**base, "PAAS_CPUS_ROUTER": "0", "PAAS_CPUS_PLANNER": "0-1"}
    placed = rc.plan(rc.load(REPO / "compose.yaml", env), free_port=ports())
    assert placed.of("router")[0].environment["PAAS_CPUS"] == "0"
    assert placed.of("planner")[0].environment["PAAS_CPUS"] == "0-1"
    assert "PAAS_CPUS" not in placed.of("simulator")[0].environment
