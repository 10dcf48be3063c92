"""Start-up, readiness and shutdown of real service processes; what a client sees when nothing answers."""

from __future__ import annotations

import signal
import subprocess
import threading
import time

import pytest

from schemas import keys
from services.planner.client import PlannerClient, PlannerTimeout, PlannerUnavailable
from tests.support.plan_requests import valid_request
from tests.support.processes import endpoint, free_port, paas_command, start_router
from tests.support.wire import ask, pack

pytestmark = pytest.mark.contract


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_stops_planner_with_exit_0_and_removes_its_token(private_router, private_services, signum):
    key = keys.alive("planner", "stop-me")
    proc = private_services.start_service("planner", "stop-me", private_router.endpoint)
    assert ask(private_router.session, pack(valid_request("before-stop"))).only()["served_by"] == "stop-me"

    proc.proc.send_signal(signum)
    assert proc.proc.wait(timeout=10) == 0, proc.log()
    private_router.watch.wait_for(key, present=False, timeout=5)
    assert f"stopping ({signal.Signals(signum).name})" in proc.log()
    assert "Traceback" not in proc.log()
    # Its queryable is gone too: the stream ends empty at once instead of timing out.
    assert ask(private_router.session, pack(valid_request()), timeout=5).count == 0


def test_router_sigterm_exits_0():
    router = start_router(instance="sigterm-router")
    try:
        assert router.proc.terminate(timeout=10) == 0, router.proc.log()
    finally:
        router.close()


def test_no_planner_raises_unavailable_quickly(private_router):
    client = PlannerClient(private_router.session, timeout=5.0)
    started = time.monotonic()
    with pytest.raises(PlannerUnavailable):
        client.plan(valid_request())
    assert time.monotonic() - started < 1.0, "an unserved key must fail at once, not at the timeout"


def test_unreachable_router_raises_unavailable():
    with pytest.raises(PlannerUnavailable, match="router"):
        PlannerClient(connect=[endpoint(free_port())])


def test_unanswered_query_raises_timeout(private_router):
    """A real queryable that holds the query without replying: the client must time out, not hang."""
    held, arrived = [], threading.Event()

    def hold(query):
        held.append(query)
        arrived.set()

    queryable = private_router.session.declare_queryable(keys.PLANNER_PLAN, hold)
    try:
        started = time.monotonic()
        with pytest.raises(PlannerTimeout):
            PlannerClient(private_router.session).plan(valid_request(), timeout=0.3)
        elapsed = time.monotonic() - started
        assert arrived.is_set()
        assert 0.25 < elapsed < 2.0, elapsed
    finally:
        queryable.undeclare()
        for q in held:
            q.drop()


def test_planner_without_router_exits_nonzero_quickly():
    result = subprocess.run(
        paas_command("planner", "--connect", endpoint(free_port()), "--instance", "lonely"),
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 1, result.stderr
    assert "zenoh" in result.stderr and "Traceback" not in result.stderr
