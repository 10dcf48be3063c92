"""A real `paas planner` with a one-request queue under a burst: every query gets exactly one PlanReply;
those that found the queue full get the structured overload error at once; the replica keeps planning."""

from __future__ import annotations

import msgpack
import pytest

from paas import bus
from schemas import keys
from services.planner.scenarios import standard_request
from tests.support.wire import ask

pytestmark = [pytest.mark.contract, pytest.mark.timeout(60)]


def test_burst_on_a_one_request_queue_gets_one_structured_reply_each(private_router, private_services):
    proc = private_services.spawn(
        "planner-overload",
        "planner",
        "--connect",
        private_router.endpoint,
        "--instance",
        "overload-1",
        env={"PAAS_PLANNER_QUEUE_SIZE": "1"},
    )
    private_router.watch.wait_for(keys.alive("planner", "overload-1"), timeout=15, proc=proc)
    session = private_router.session
    payload = bus.encode(standard_request(50))
    streams = [session.get(keys.PLANNER_PLAN, payload=payload, timeout=20) for _ in range(25)]
    replies = [[r.ok.payload.to_bytes() for r in s if r.ok is not None] for s in streams]
    assert all(len(r) == 1 for r in replies)
    decoded = [msgpack.unpackb(r[0]) for r in replies]
    ok = [d for d in decoded if d["status"] == "ok"]
    overloaded = [d for d in decoded if d["status"] == "error"]
    assert len(ok) >= 2 and len(ok) + len(overloaded) == 25
    assert len(overloaded) >= 10  # a 50-obstacle plan takes milliseconds; the burst arrives at once
    for d in overloaded:
        assert d["error"]["code"] == "internal_error" and "queue is full" in d["error"]["message"]
        assert d["served_by"] == "overload-1"
    after = msgpack.unpackb(ask(session, payload).ok[0])
    assert after["status"] == "ok" and after["served_by"] == "overload-1"
