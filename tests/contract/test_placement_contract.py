"""`paas --cpus` / `PAAS_CPUS`: real router and planner processes run on the CPUs given, or fail at start-up."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from paas import placement
from paas.launcher import child_env, paas_command, running_services
from services.planner.client import PlannerClient
from services.planner.scenarios import standard_request


def _threads_cpus(pid: int) -> list[frozenset[int]]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        status = (task / "status").read_text().splitlines()
        line = next(x for x in status if x.startswith("Cpus_allowed_list"))
        out.append(placement.parse_cpus(line.split(":", 1)[1].strip()))
    return out


@pytest.mark.timeout(60)
def test_router_and_planner_run_every_thread_on_the_cpu_given_and_still_answer():
    cpu = min(placement.allowed_cpus())
    with running_services(planners=1, env={placement.CPUS_ENV: str(cpu)}) as stack:
        with PlannerClient(connect=[stack.endpoint], timeout=5.0) as client:
            reply = client.plan(standard_request(10))
        assert reply.status == "ok"
        for proc in (stack.router, *stack.planners):
            cpus = _threads_cpus(proc.proc.pid)
            assert len(cpus) > 1, "a Zenoh session runs threads of its own"
            assert set(cpus) == {frozenset({cpu})}, proc.name


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    ("argv", "env", "message"),
    [
        (["--cpus", "4096", "router"], {}, "--cpus: CPUs [4096] are not a subset"),
        (["--cpus=0-x", "planner"], {}, "--cpus: '0-x'"),
        (["router"], {placement.CPUS_ENV: "zero"}, "PAAS_CPUS: 'zero'"),
    ],
)
def test_a_bad_cpu_list_fails_at_start_up_with_exit_code_2(argv, env, message):
    done = subprocess.run(paas_command(*argv), env=child_env(env), capture_output=True, text=True, timeout=25)
    assert done.returncode == 2, done.stderr
    assert "configuration error" in done.stderr and message in done.stderr
