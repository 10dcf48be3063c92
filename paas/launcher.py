"""Start PaaS services as real processes on loopback, wait until they are ready, stop them for sure.

Used by `paas demo`, the round-trip benchmark and the contract tests:

    with running_services(planners=2) as stack:
        PlannerClient(connect=[stack.endpoint]).plan(request)

Readiness is each service's liveliness token, seen through a liveliness
subscriber (event-driven, no sleeps); the router is reached with Zenoh's own
connect retry. Stopping is SIGTERM, then SIGKILL after a grace period.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

import zenoh

from paas import bus
from schemas import keys

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
"""Directory holding the `paas`, `schemas` and `services` packages (the repository, or site-packages)."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def paas_command(*args: str) -> list[str]:
    """argv running the `paas` CLI with this interpreter (works without installing the package)."""
    return [sys.executable, "-m", "paas.cli", *args]


def child_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """Environment of a child: packages importable, unbuffered, no PAAS_* settings inherited."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PAAS_")}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PACKAGE_ROOT), env.get("PYTHONPATH", "")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra or {})
    return env


class ServiceProcess:
    """One child process with stdout and stderr in a log file; `stop()` is SIGTERM, then SIGKILL.

    `new_session=True` starts it in its own session and process group (`paas up` stops its children
    itself, in order, instead of letting a terminal's Ctrl-C hit them all at once).
    """

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        *,
        env: dict[str, str] | None = None,
        cwd: Path | None = None,
        new_session: bool = False,
    ) -> None:
        self.name = name
        self.argv = list(argv)
        self._log = tempfile.NamedTemporaryFile(prefix=f"paas-{name}-", suffix=".log", delete=False)  # noqa: SIM115
        self.log_path = Path(self._log.name)
        self.proc = subprocess.Popen(
            self.argv,
            cwd=cwd,
            env=child_env(env),
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=new_session,  # own process group: a terminal's Ctrl-C reaches only the parent
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def returncode(self) -> int | None:
        return self.proc.returncode

    def running(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def terminate(self, timeout: float = 10.0) -> int:
        """SIGTERM and wait for the exit code (raises subprocess.TimeoutExpired if it hangs)."""
        if self.running():
            self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout=timeout)

    def stop(self, timeout: float = 5.0) -> int | None:
        """Make sure the process is gone: SIGTERM, then SIGKILL after `timeout` seconds."""
        try:
            return self.terminate(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(timeout=5.0)
        finally:
            self._log.close()

    def cleanup(self) -> None:
        """Remove the log file (after `stop()`)."""
        with contextlib.suppress(OSError):
            self.log_path.unlink()

    def __repr__(self) -> str:
        return f"ServiceProcess({self.name!r}, pid={self.pid}, rc={self.proc.returncode})"


class LivelinessWatch:
    """Tracks the liveliness tokens under one selector through a subscriber with history."""

    def __init__(self, session: zenoh.Session, selector: str = keys.ALIVE_ALL) -> None:
        self._cond = threading.Condition()
        self._alive: set[str] = set()
        self._sub = session.liveliness().declare_subscriber(selector, self._on_sample, history=True)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(str(sample.key_expr))
            else:
                self._alive.discard(str(sample.key_expr))
            self._cond.notify_all()

    def alive(self) -> set[str]:
        with self._cond:
            return set(self._alive)

    def wait_for(
        self, key: str, *, present: bool = True, timeout: float = 15.0, proc: ServiceProcess | None = None
    ) -> None:
        """Until token `key` is alive (present=False: gone); raises TimeoutError, or at once if `proc` dies."""

        def done() -> bool:
            died = present and proc is not None and not proc.running()
            return died or (key in self._alive) == present

        with self._cond:
            self._cond.wait_for(done, timeout=timeout)
            reached = (key in self._alive) == present
        if not reached:
            state = "appear" if present else "disappear"
            why = f"{proc.name} exited with {proc.returncode}" if proc is not None and not proc.running() else ""
            detail = f"\n--- {proc.name} log ---\n{proc.log()}" if proc is not None else ""
            raise TimeoutError(f"liveliness token {key} did not {state} within {timeout} s {why}{detail}")

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._sub.undeclare()


@dataclasses.dataclass
class Stack:
    """A running router and planner replicas: `endpoint` to connect to, `session` already connected."""

    endpoint: str
    session: zenoh.Session
    watch: LivelinessWatch
    router: ServiceProcess
    planners: list[ServiceProcess]
    instances: list[str]

    def logs(self) -> str:
        return "\n".join(f"--- {p.name} ---\n{p.log()}" for p in (self.router, *self.planners))


def start_router(
    ep: str,
    *,
    instance: str = "router",
    timeout: float = 15.0,
    log_level: str = "warning",
    env: dict[str, str] | None = None,
) -> tuple[ServiceProcess, zenoh.Session, LivelinessWatch]:
    """A `paas router` listening on `ep` (`env`: extra variables), plus a client session on it once its
    token is seen."""
    proc = ServiceProcess(
        f"router-{instance}",
        paas_command("router", "--listen", ep, "--instance", instance, "--log-level", log_level),
        env=env,
    )
    session = watch = None
    try:
        try:
            session = bus.open_session([ep], connect_timeout=timeout)
        except zenoh.ZError as exc:
            raise RuntimeError(f"router at {ep} not reachable ({exc}):\n{proc.log()}") from None
        watch = LivelinessWatch(session)
        watch.wait_for(keys.alive("router", instance), timeout=timeout, proc=proc)
    except BaseException:
        if watch is not None:
            watch.close()
        if session is not None:
            session.close()
        proc.stop()
        proc.cleanup()
        raise
    return proc, session, watch


def start_planner(
    ep: str,
    instance: str,
    watch: LivelinessWatch,
    *,
    timeout: float = 15.0,
    log_level="info",
    env: dict[str, str] | None = None,
):
    """A `paas planner` replica on router `ep` (`env`: extra variables), returned once `watch` sees its
    liveliness token."""
    proc = ServiceProcess(
        f"planner-{instance}",
        paas_command("planner", "--connect", ep, "--instance", instance, "--log-level", log_level),
        env=env,
    )
    try:
        watch.wait_for(keys.alive("planner", instance), timeout=timeout, proc=proc)
    except BaseException:
        proc.stop()
        proc.cleanup()
        raise
    return proc


@contextlib.contextmanager
def running_services(
    planners: int = 1,
    *,
    port: int | None = None,
    timeout: float = 15.0,
    keep_logs: bool = False,
    env: dict[str, str] | None = None,
) -> Iterator[Stack]:
    """A router on a free loopback port and `planners` replicas (`planner-1`, ...), stopped on exit;
    `env`: extra variables of the router and the replicas (e.g. `PAAS_CPUS`)."""
    ep = endpoint(port or free_port())
    router, session, watch = start_router(ep, timeout=timeout, env=env)
    procs: list[ServiceProcess] = []
    instances = [f"planner-{i + 1}" for i in range(planners)]
    try:
        for instance in instances:
            procs.append(start_planner(ep, instance, watch, timeout=timeout, env=env))
        yield Stack(ep, session, watch, router, procs, instances)
    finally:
        for proc in reversed(procs):
            proc.stop()
        watch.close()
        session.close()
        router.stop()
        if not keep_logs:
            for proc in (*procs, router):
                proc.cleanup()
