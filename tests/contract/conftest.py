"""Shared fixtures of the contract tests: a real router, a real planner, all on loopback."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.support.processes import Router, ServiceProcess, ServiceSet, start_router

PLANNER_INSTANCE = "contract-p1"


@pytest.fixture(scope="session")
def router() -> Iterator[Router]:
    """One `paas router` for the whole contract run, with a client session and liveliness watch."""
    r = start_router(instance="contract-router")
    yield r
    r.close()


@pytest.fixture(scope="session")
def planner(router: Router) -> Iterator[ServiceProcess]:
    """One `paas planner` replica on the shared router, ready when its liveliness token is."""
    services = ServiceSet(router.watch)
    proc = services.start_service("planner", PLANNER_INSTANCE, router.endpoint)
    yield proc
    services.stop_all()


@pytest.fixture
def services(router: Router) -> Iterator[ServiceSet]:
    """Extra services on the shared router, all stopped at the end of the test."""
    s = ServiceSet(router.watch)
    yield s
    s.stop_all()


@pytest.fixture
def private_router() -> Iterator[Router]:
    """A router of this test alone (for tests that need to know exactly what serves which key)."""
    r = start_router(instance="private-router")
    yield r
    r.close()


@pytest.fixture
def private_services(private_router: Router) -> Iterator[ServiceSet]:
    s = ServiceSet(private_router.watch)
    yield s
    s.stop_all()
