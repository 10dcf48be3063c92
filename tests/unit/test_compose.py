"""compose.yaml follows the Compose Specification and runs every service through the `paas` CLI."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from paas import cli
from paas.runner import compose as rc
from tests.support.deployment import COMPOSE_START_ORDER

REPO = Path(__file__).resolve().parents[2]
COMPOSE = REPO / "compose.yaml"
SERVICES = {"router", "planner", "recorder", "simulator", "prediction", "localization", "perception", "pipeline"}


@pytest.fixture(scope="module")
def doc() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


@pytest.fixture(scope="module")
def services(doc) -> dict:
    return {n: rc.interpolate_tree(s, {}) for n, s in doc["services"].items()}


def test_no_obsolete_top_level_keys(doc):
    assert "version" not in doc
    assert "name" not in doc
    assert set(doc) - {"services", "networks", "volumes", "configs", "secrets"} <= {
        k for k in doc if k.startswith("x-")
    }


def test_every_service_is_a_paas_command_of_one_image(services):
    assert set(services) == SERVICES
    for name, svc in services.items():
        assert svc["build"]["context"] == ".", name
        assert svc["build"]["args"]["BASE_IMAGE"] == "python:3.11-slim", "default base image"
        assert svc["image"] == "paas:latest", name
        assert svc["command"][0] == "paas", name
    assert (REPO / "Dockerfile").is_file()
    assert "ARG BASE_IMAGE" in (REPO / "Dockerfile").read_text()


def test_commands_parse_with_the_paas_cli(services):
    """Each command (and each healthcheck) is accepted by the real `paas` argument parser."""
    for name, svc in services.items():
        for argv in (svc["command"], svc["healthcheck"]["test"][1:]):
            assert argv[1] in cli.COMMANDS, (name, argv)
            args = cli.build_parser(argv[1]).parse_args(argv[1:])
            assert callable(args.func), (name, argv)


def test_healthchecks_check_the_liveliness_token_of_the_service_itself(services):
    liveliness_name = {
        "router": "router",
        "planner": "planner",
        "recorder": "recorder",
        "simulator": "simulator",
        "prediction": "prediction",
        "localization": "localization",
        "perception": "perception",
        "pipeline": "pipeline",
    }
    for name, svc in services.items():
        test = svc["healthcheck"]["test"]
        assert test[0] == "CMD", name
        assert rc.health_service(test) == liveliness_name[name], name
        if name != "router":
            assert "--local" in test, f"{name}: a replica's health is its own token, not any instance's"
            assert "tcp/router:7447" in svc["command"], name


def test_start_order_follows_healthy_dependencies(services):
    for name, svc in services.items():
        for dep, spec in (svc.get("depends_on") or {}).items():
            assert spec == {"condition": "service_healthy"}, (name, dep)
    deps = {n: list(s.get("depends_on") or {}) for n, s in services.items()}
    assert rc.start_order(deps) == COMPOSE_START_ORDER
    # the recorder is up before the first tick, the pipeline (which starts the clock) last
    assert {"planner", "recorder"} <= set(deps["simulator"])
    assert {"planner", "prediction", "localization", "perception"} <= set(deps["pipeline"])
    assert {"--lidar", "--camera"} <= set(services["simulator"]["command"]), "the sensors perception reads"


def test_one_shot_services_and_restart_policies(services):
    assert services["simulator"]["restart"] == "no", "one scenario run, then the stack stops"
    assert services["pipeline"]["restart"] == "on-failure", "restarted after a crash, not after a clean stop"
    assert services["pipeline"]["environment"]["PAAS_PIPELINE_EXIT_WHEN_FINISHED"] == "false", (
        "only the simulator exits"
    )
    assert services["recorder"]["restart"] == "no", "a restart would replace the recording"
    for name in ("router", "planner", "prediction", "localization", "perception"):
        assert services[name]["restart"] == "unless-stopped", name


def test_planner_scales(services):
    planner = services["planner"]
    assert "container_name" not in planner
    assert "ports" not in planner, "published host ports would collide between replicas"
    assert "hostname" not in planner, "instance ids derive from the (distinct) container hostnames"


def test_scenario_session_and_output_come_from_variables(doc):
    env = {"PAAS_SCENARIO": "cut_in", "PAAS_SESSION": "s1", "PAAS_OUT": "/tmp/o"}
    sim = rc.interpolate_tree(doc["services"]["simulator"], env)
    assert sim["command"][sim["command"].index("--scenario") + 1] == "scenarios/cut_in.yaml"
    assert sim["command"][sim["command"].index("--session") + 1] == "s1"
    assert sim["volumes"] == ["/tmp/o:/data", "../shared/maps/carla:/maps:ro"]
    assert sim["environment"]["PAAS_MAPS_DIR"] == "/maps", "the simulator loads the towns from the mount"
    rec = rc.interpolate_tree(doc["services"]["recorder"], env)
    assert rec["command"][2] == "/data/s1.mcap"
    defaults = rc.interpolate_tree(doc["services"]["simulator"], {})
    scenario = defaults["command"][defaults["command"].index("--scenario") + 1]
    assert (REPO / scenario).is_file(), scenario


def _compose_cli() -> list[str] | None:
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    if shutil.which("docker"):
        probe = subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=30)
        if probe.returncode == 0:
            return ["docker", "compose"]
    return None


def test_docker_compose_config_accepts_it():
    cli_ = _compose_cli()
    if cli_ is None:
        pytest.skip(
            "SKIPPED: docker-compose (or the docker compose plugin) is not installed, so compose.yaml was "
            "not checked by `docker-compose config`; only the structural tests above ran"
        )
    result = subprocess.run(
        [*cli_, "-f", str(COMPOSE), "config", "-q"], capture_output=True, text=True, timeout=60, cwd=REPO
    )
    assert result.returncode == 0, result.stderr
