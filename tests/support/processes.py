"""Real PaaS service processes for tests: spawn, wait for liveliness tokens, always stop at teardown.

Builds on paas.launcher (the same code `paas demo` uses). Any service started as
`python -m paas.cli <service> --connect EP --instance ID ...` fits: the router,
planner replicas, later the simulator. Readiness is the liveliness token, seen
through a liveliness subscriber (event-driven: no sleeps, no polling).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import zenoh

from paas import launcher
from paas.launcher import LivelinessWatch, ServiceProcess, child_env, endpoint, free_port, paas_command
from schemas import keys

REPO = Path(__file__).resolve().parents[2]

__all__ = [
    "REPO",
    "LivelinessWatch",
    "Router",
    "ServiceProcess",
    "ServiceSet",
    "child_env",
    "endpoint",
    "free_port",
    "paas_command",
    "start_router",
]


class ServiceSet:
    """Services started on one router; `stop_all()` (fixture teardown) stops every one, newest first."""

    def __init__(self, watch: LivelinessWatch) -> None:
        self.watch = watch
        self.processes: list[ServiceProcess] = []

    def spawn(self, name: str, *args: str, env: dict[str, str] | None = None) -> ServiceProcess:
        """`paas <args...>` with no readiness wait."""
        proc = ServiceProcess(name, paas_command(*args), env=env, cwd=REPO)
        self.processes.append(proc)
        return proc

    def start_service(
        self, service: str, instance: str, connect: str, *args: str, timeout: float = 15.0
    ) -> ServiceProcess:
        """`paas <service> --connect <connect> --instance <instance> ...`, returned once its token is alive."""
        proc = self.spawn(f"{service}-{instance}", service, "--connect", connect, "--instance", instance, *args)
        self.watch.wait_for(keys.alive(service, instance), timeout=timeout, proc=proc)
        return proc

    def stop_all(self) -> None:
        for proc in reversed(self.processes):
            proc.stop()
        for proc in self.processes:
            proc.cleanup()
        self.processes.clear()


@dataclasses.dataclass
class Router:
    """A running `paas router` with a client session and a liveliness watch on it."""

    proc: ServiceProcess
    endpoint: str
    session: zenoh.Session
    watch: LivelinessWatch

    def close(self) -> None:
        self.watch.close()
        self.session.close()
        self.proc.stop()
        self.proc.cleanup()


def start_router(port: int | None = None, *, instance: str = "test-router", timeout: float = 15.0) -> Router:
    """A `paas router` on a free loopback port, ready when a client session sees its token."""
    ep = endpoint(port or free_port())
    proc, session, watch = launcher.start_router(ep, instance=instance, timeout=timeout)
    return Router(proc, ep, session, watch)
