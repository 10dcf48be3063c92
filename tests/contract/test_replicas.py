"""Planner replicas declare the same queryable, not complete: Zenoh spreads the queries over them."""

from __future__ import annotations

import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import pytest

from schemas import keys
from tests.support.plan_requests import light_request
from tests.support.wire import ask, pack

pytestmark = pytest.mark.contract

REPLICAS = ("replica-a", "replica-b")
QUERIES = 200


def _views_converge(session, probes: int = 20, timeout: float = 20.0) -> bool:
    """Until `probes` consecutive probe queries get exactly one reply each: every replica then counts the others.

    A replica starts answering as soon as its token is up, but another's token reaches its liveliness subscriber
    a little later; while their views differ a query may get two replies (paas.bus.ReplicaShard). A probe whose
    owner differs between the views is answered twice; half of them are, so 20 single answers in a row mean
    the views agree (a chance of ~1e-6 otherwise)."""
    deadline, run, i = time.monotonic() + timeout, 0, 0
    while time.monotonic() < deadline:
        replies = ask(session, pack(light_request(f"probe{i}")), timeout=10)
        run = run + 1 if replies.count == 1 else 0
        if run >= probes:
            return True
        i += 1
    return False


def test_two_replicas_share_200_queries_each_answered_once(private_router, private_services):
    for instance in REPLICAS:
        private_services.start_service("planner", instance, private_router.endpoint)
    assert _views_converge(private_router.session), "the replicas never agreed on who is alive"

    def one(i: int) -> tuple[str, str]:
        reply = ask(private_router.session, pack(light_request(f"q{i}")), timeout=10).only()
        assert reply["status"] in ("ok", "fallback"), reply["error"]
        return reply["request_id"], reply["served_by"]

    with ThreadPoolExecutor(max_workers=8) as pool:
        results = list(pool.map(one, range(QUERIES)))

    assert [rid for rid, _ in results] == [f"q{i}" for i in range(QUERIES)], "each reply answers its own query"
    served = Counter(by for _, by in results)
    assert sum(served.values()) == QUERIES
    assert set(served) == set(REPLICAS), served
    assert min(served.values()) > 0, served


def test_replicas_joining_and_leaving_under_load_leave_no_query_unanswered(private_router, private_services):
    """Queries keep flowing while a replica joins and another leaves (SIGTERM): every one is answered."""
    first = private_services.start_service("planner", "churn-a", private_router.endpoint)
    counts: list[int] = []
    progress = threading.Condition()
    stop = threading.Event()

    def load() -> None:
        i = 0
        while not stop.is_set():
            replies = ask(private_router.session, pack(light_request(f"churn{i}")), timeout=10)
            with progress:
                counts.append(len(replies.ok))
                progress.notify_all()
            assert not replies.errors, replies.errors
            i += 1

    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = [pool.submit(load) for _ in range(2)]
        private_services.start_service("planner", "churn-b", private_router.endpoint)
        assert first.terminate(timeout=10) == 0
        private_router.watch.wait_for(keys.alive("planner", "churn-a"), present=False)
        with progress:  # 20 more queries after the change, served by churn-b alone
            n_before = len(counts)
            progress.wait_for(lambda: len(counts) >= n_before + 20 or any(f.done() for f in futures), timeout=20)
        stop.set()
        for f in futures:
            f.result()
    assert 0 not in counts, "a query went unanswered"
    assert all(c <= 2 for c in counts)
    assert counts[-10:] == [1] * 10
