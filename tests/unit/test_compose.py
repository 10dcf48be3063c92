"""compose.yaml follows the Compose Specification and runs every service through the `paas` CLI."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
COMPOSE = REPO / "compose.yaml"


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def test_no_obsolete_top_level_keys(compose):
    assert "version" not in compose
    assert "name" not in compose
    assert set(compose) - {"services", "networks", "volumes", "configs", "secrets"} <= {
        k for k in compose if k.startswith("x-")
    }


def test_services_and_image(compose):
    services = compose["services"]
    assert set(services) == {"router", "planner"}
    for name, svc in services.items():
        assert svc["build"] == ".", name
        assert svc["image"] == "paas:latest", name
        assert svc["command"][0] == "paas", name
        assert svc["healthcheck"]["test"][0] in ("CMD", "CMD-SHELL"), name
    assert (REPO / "Dockerfile").is_file()


def test_commands(compose):
    services = compose["services"]
    assert services["router"]["command"] == ["paas", "router", "--listen", "tcp/0.0.0.0:7447"]
    assert services["planner"]["command"] == ["paas", "planner", "--connect", "tcp/router:7447"]
    assert services["planner"]["healthcheck"]["test"][1:4] == ["paas", "health", "planner"]
    assert services["router"]["healthcheck"]["test"][1:4] == ["paas", "health", "router"]


def test_planner_waits_for_a_healthy_router(compose):
    assert compose["services"]["planner"]["depends_on"] == {"router": {"condition": "service_healthy"}}


def test_planner_scales(compose):
    planner = compose["services"]["planner"]
    assert "container_name" not in planner
    assert "ports" not in planner, "published host ports would collide between replicas"
    assert "hostname" not in planner, "instance ids derive from the (distinct) container hostnames"


def _compose_cli() -> list[str] | None:
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    if shutil.which("docker"):
        probe = subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=30)
        if probe.returncode == 0:
            return ["docker", "compose"]
    return None


def test_docker_compose_config_accepts_it():
    cli = _compose_cli()
    if cli is None:
        pytest.skip("neither docker-compose nor the docker compose plugin is installed")
    result = subprocess.run([*cli, "-f", str(COMPOSE), "config", "-q"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
