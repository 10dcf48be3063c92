"""The `paas plan` / `paas health` commands and the zenoh+msgpack-only example, as real processes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.contract.conftest import PLANNER_INSTANCE
from tests.support.plan_requests import valid_request
from tests.support.processes import REPO, child_env, endpoint, free_port, paas_command

pytestmark = pytest.mark.contract


def _run(argv, *, stdin: str | None = None, cwd=REPO, env=None) -> subprocess.CompletedProcess:
    env = child_env() if env is None else env
    return subprocess.run(argv, input=stdin, capture_output=True, text=True, timeout=30, cwd=cwd, env=env)


def test_plan_file_prints_the_reply_as_json(router, planner, tmp_path):
    request = tmp_path / "request.json"
    request.write_text(json.dumps(valid_request("cli-1")))
    result = _run(paas_command("plan", str(request), "--connect", router.endpoint))
    assert result.returncode == 0, result.stderr
    reply = json.loads(result.stdout)
    assert reply["request_id"] == "cli-1"
    assert reply["status"] in ("ok", "fallback")
    assert reply["trajectory"]["t"][0] == 0.0
    assert reply["served_by"] == PLANNER_INSTANCE


def test_plan_stdin_error_status_exits_1(router, planner):
    result = _run(paas_command("plan", "-", "--connect", router.endpoint), stdin=json.dumps(valid_request(style=3)))
    assert result.returncode == 1, result.stderr
    reply = json.loads(result.stdout)
    assert reply["status"] == "error"
    assert reply["error"]["code"] == "invalid_value"


def test_plan_without_planner_exits_3(private_router, tmp_path):
    request = tmp_path / "request.json"
    request.write_text(json.dumps(valid_request()))
    result = _run(paas_command("plan", str(request), "--connect", private_router.endpoint))
    assert result.returncode == 3
    assert "PlannerUnavailable" in result.stderr
    assert result.stdout == ""


@pytest.mark.parametrize(
    ("args", "code"),
    [
        (["planner"], 0),
        (["planner", "--instance", PLANNER_INSTANCE], 0),
        (["planner", "--instance", "no-such-replica"], 1),
        (["router"], 0),
        (["simulator", "--timeout", "0.3"], 1),
    ],
    ids=["planner", "planner-instance", "planner-wrong-instance", "router", "absent-service"],
)
def test_health_exit_code(router, planner, args, code):
    result = _run(paas_command("health", *args, "--connect", router.endpoint))
    assert result.returncode == code, result.stdout + result.stderr


def test_health_without_router_exits_1():
    result = _run(paas_command("health", "router", "--connect", endpoint(free_port())))
    assert result.returncode == 1


def test_example_client_runs_without_the_project_on_its_path(router, planner, tmp_path):
    env = {k: v for k, v in child_env().items() if k != "PYTHONPATH"}
    example = REPO / "examples" / "plan_client.py"
    result = _run([sys.executable, str(example), "--connect", router.endpoint], cwd=tmp_path, env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"served by: {PLANNER_INSTANCE}" in result.stdout
    assert any(f"status:    {s}" in result.stdout for s in ("ok", "fallback")), result.stdout
    assert "trajectory:" in result.stdout
