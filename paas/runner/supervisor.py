"""Run a compose plan as local processes: start order, health, restarts with back-off, logs, clean stop.

One loop (every `POLL_S`) does everything, so there is no shared state between threads but the
liveliness watch:

* a replica starts once every `depends_on` condition of it holds: `service_started` (all replicas of
  the dependency launched), `service_healthy` (all of them hold their liveliness token
  `keys.alive(SERVICE, instance)`, SERVICE from the compose healthcheck `paas health SERVICE`, instance
  the `--instance` flag or the default `<hostname>-<pid>` of the child), `service_completed_successfully`;
* a replica that exits is restarted when its compose `restart` policy says so, after
  `compose.restart_delay` (Docker's doubling back-off, reset after `STABLE_S` up), dependencies not
  waited for again (as Docker does);
* every child writes to its own log file (paas.launcher.ServiceProcess); the loop copies new lines to
  the console as `name | line`;
* the run ends when the `until` service has exited for good (the simulator's scenario is over), on
  Ctrl-C / SIGTERM / SIGHUP, or when a dependency fails to start; then every replica gets SIGTERM,
  dependents first, and SIGKILL after its `stop_grace_period`. Children run in their own process
  group, so a terminal's Ctrl-C reaches only the runner, which stops them in order; a second Ctrl-C
  kills them at once.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from paas import bus
from paas.launcher import LivelinessWatch, ServiceProcess, paas_command
from paas.runner.compose import STABLE_S, Plan, Replica, restart_delay
from schemas import keys

POLL_S = 0.05
_ROUTINE = re.compile(r"^\d\d:\d\d:\d\d (DEBUG|INFO) ")
"""Log lines a `quiet` service does not show (paas.log's format); warnings, errors, tracebacks still show."""


@dataclasses.dataclass
class Restart:
    """One unplanned exit and what followed (times in s since the runner started)."""

    id: str
    returncode: int
    exited_at: float
    started_at: float | None = None
    healthy_at: float | None = None

    @property
    def down_s(self) -> float | None:
        """Exit -> healthy again (token back), or None while it is not."""
        return None if self.healthy_at is None else self.healthy_at - self.exited_at


@dataclasses.dataclass
class State:
    """What the loop knows about one replica."""

    replica: Replica
    proc: ServiceProcess | None = None
    started: bool = False  # launched at least once
    done: bool = False  # exited and will not be restarted
    healthy: bool = False
    token: str | None = None
    launched_at: float = 0.0
    next_start: float | None = None
    failures: int = 0
    restarts: int = 0
    returncode: int | None = None
    log_file: object = None
    partial: bytes = b""
    history: list[Restart] = dataclasses.field(default_factory=list)

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.running()


class DependencyFailedError(RuntimeError):
    """A service others wait for exited for good, or did not become healthy in time."""


class Supervisor:
    """Runs `plan` (see module doc); `run()` blocks and returns the exit code, `stop()` ends it from anywhere."""

    def __init__(
        self,
        plan: Plan,
        *,
        cwd: Path | None = None,
        until: str | None = None,
        out: TextIO | None = None,
        health_timeout: float = 90.0,
        backoff: Callable[[int], float] = restart_delay,
        quiet: set[str] | None = None,
    ) -> None:
        self.plan = plan
        self.cwd = cwd
        self.until = until
        self.out = out or sys.stdout
        self.health_timeout = health_timeout
        self.backoff = backoff
        self.quiet = quiet or set()
        self.states = {r.id: State(r) for r in plan.replicas}
        self.t0 = time.monotonic()
        self.stop_reason = ""
        self.returncode: int | None = None
        self.error = ""
        self._stop = threading.Event()
        self._signals = 0
        self._session = None
        self.watch: LivelinessWatch | None = None
        self._connecting: threading.Thread | None = None
        self._width = max([len(r.id) for r in plan.replicas] + [2])
        self._lock = threading.Lock()

    # ---------------------------------------------------------------- public API
    def now(self) -> float:
        return time.monotonic() - self.t0

    def stop(self, reason: str = "stop requested") -> None:
        if not self._stop.is_set():
            self.stop_reason = reason
        self._stop.set()

    def wait_stopping(self, timeout: float) -> bool:
        """True once the run is ending (or `timeout` s passed: False)."""
        return self._stop.wait(timeout)

    def pid(self, rid: str) -> int | None:
        st = self.states[rid]
        return st.proc.pid if st.running else None

    def healthy(self, rid: str) -> bool:
        return self.states[rid].healthy

    def restarts(self) -> list[Restart]:
        return sorted((r for st in self.states.values() for r in st.history), key=lambda r: r.exited_at)

    def say(self, text: str) -> None:
        self._emit("up", text)

    def emit(self, who: str, text: str) -> None:
        """Print `text` line by line with the prefix `who` (e.g. a client running beside the services)."""
        for line in text.splitlines():
            self._emit(who, line)

    # ---------------------------------------------------------------- the loop
    def run(self) -> int:
        """Start, supervise, stop; the exit code (the `until` service's, else 0; 1 when a start failed)."""
        previous = self._install_signals()
        try:
            try:
                while not self._stop.is_set():
                    self._step()
                    self._stop.wait(POLL_S)
            except DependencyFailedError as exc:
                self.error = str(exc)
                self.say(f"error: {exc}")
                self.stop_reason = self.stop_reason or "a dependency failed"
                self.returncode = 1
            self.say(f"stopping ({self.stop_reason}) ...")
            self._shutdown()
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        if self.returncode is None:
            until = [s for s in self.states.values() if s.replica.name == self.until]
            self.returncode = max((s.returncode or 0 for s in until), default=0)
        return self.returncode

    def _step(self) -> None:
        now = time.monotonic()
        self._tail_logs()
        self._check_health()
        for st in self.states.values():
            if st.proc is not None and not st.running and not st.done and st.next_start is None:
                self._exited(st, now)
            if st.done or st.running:
                continue
            if st.next_start is not None:
                if now >= st.next_start:
                    self._launch(st)
            elif not st.started and self._ready(st):
                self._launch(st)
        self._check_start_timeouts(now)
        if self.until and self.until in self.plan.services():
            until = [s for s in self.states.values() if s.replica.name == self.until]
            if all(s.done for s in until):
                codes = ", ".join(str(s.returncode) for s in until)
                self.stop(f"{self.until} finished (exit {codes})")
        elif self.states and all(s.done for s in self.states.values()):
            self.stop("every service exited")

    def _ready(self, st: State) -> bool:
        for dep, condition in st.replica.depends_on.items():
            deps = [s for s in self.states.values() if s.replica.name == dep]
            if condition == "service_started" and not all(s.started for s in deps):
                return False
            if condition == "service_healthy":
                for s in deps:
                    if s.done and not s.healthy:
                        raise DependencyFailedError(
                            f"{s.replica.id} exited ({s.returncode}) before it was healthy; "
                            f"{st.replica.id} needs it\n{self._log_tail(s)}"
                        )
                    if not s.healthy:
                        return False
            if condition == "service_completed_successfully":
                for s in deps:
                    if s.done and s.returncode != 0:
                        raise DependencyFailedError(
                            f"{s.replica.id} exited with {s.returncode}; {st.replica.id} needs 0"
                        )
                    if not s.done:
                        return False
        return True

    def _launch(self, st: State) -> None:
        r = st.replica
        restart = st.started
        st.proc = ServiceProcess(r.id, paas_command(*r.argv[1:]), env=r.environment, cwd=self.cwd, new_session=True)
        st.started, st.healthy, st.next_start, st.returncode = True, False, None, None
        st.launched_at = time.monotonic()
        if st.log_file is not None:
            st.log_file.close()
        st.log_file = open(st.proc.log_path, "rb")  # noqa: SIM115
        st.partial = b""
        instance = r.instance or f"{bus.default_instance_prefix()}{st.proc.pid}"
        st.token = keys.alive(r.health, instance) if r.health else None
        if restart and st.history:
            st.history[-1].started_at = self.now()
        what = "restarted" if restart else "started"
        self.say(f"{what} {r.id} (pid {st.proc.pid}): {' '.join(r.argv)}")
        if r.argv[1] == "router" and self.watch is None and self._connecting is None:
            self._connect()
        if not r.health:
            st.healthy = True  # nothing to check: started counts as healthy

    def _exited(self, st: State, now: float) -> None:
        self._tail_logs(st)
        rc = st.proc.returncode
        st.returncode = rc
        st.healthy = False
        up = now - st.launched_at
        if up >= STABLE_S:
            st.failures = 0
        policy = st.replica.restart
        stopping_by_itself = st.replica.name == self.until
        if policy.restarts(rc, st.restarts) and not stopping_by_itself:
            st.failures += 1
            st.restarts += 1
            delay = self.backoff(st.failures)
            st.next_start = now + delay
            st.history.append(Restart(st.replica.id, rc, self.now()))
            self.say(f"{st.replica.id} exited ({_describe(rc)}) after {up:.1f} s; restart in {delay:.2f} s")
        else:
            st.done = True
            self.say(f"{st.replica.id} exited ({_describe(rc)}) after {up:.1f} s")

    # ---------------------------------------------------------------- health
    def _connect(self) -> None:
        """Open the runner's own session on the router (a thread: opening retries until it is up)."""
        endpoint = self.plan.endpoint

        def connect() -> None:
            try:
                session = bus.open_session([endpoint] if endpoint else None, connect_timeout=self.health_timeout)
                watch = LivelinessWatch(session)
            except Exception as exc:
                self.say(f"cannot reach the router at {endpoint}: {exc}")
                return
            with self._lock:
                if self._stop.is_set():
                    watch.close()
                    session.close()
                    return
                self._session, self.watch = session, watch

        self._connecting = threading.Thread(target=connect, name="up-connect", daemon=True)
        self._connecting.start()

    def _check_health(self) -> None:
        if self.watch is None:
            if self._connecting is None and any(s.started for s in self.states.values()):
                self._connect()  # no router in the plan: the bus is elsewhere
            return
        alive = self.watch.alive()
        for st in self.states.values():
            if st.token is None or not st.running:
                continue
            now_healthy = st.token in alive
            if now_healthy and not st.healthy:
                took = time.monotonic() - st.launched_at
                self.say(f"{st.replica.id} healthy after {took:.1f} s ({st.token})")
                if st.history and st.history[-1].healthy_at is None:
                    st.history[-1].healthy_at = self.now()
            elif st.healthy and not now_healthy:
                self.say(f"{st.replica.id} lost its liveliness token")
            st.healthy = now_healthy

    def _check_start_timeouts(self, now: float) -> None:
        for st in self.states.values():
            waited_on = any(st.replica.name in o.replica.depends_on and not o.started for o in self.states.values())
            if st.running and not st.healthy and waited_on and now - st.launched_at > self.health_timeout:
                raise DependencyFailedError(
                    f"{st.replica.id} not healthy after {self.health_timeout:g} s (no {st.token})\n{self._log_tail(st)}"
                )

    # ---------------------------------------------------------------- logs
    def _emit(self, who: str, line: str) -> None:
        with self._lock:
            self.out.write(f"{who:<{self._width}} | {line}\n")
            self.out.flush()

    def _tail_logs(self, only: State | None = None) -> None:
        for st in [only] if only is not None else self.states.values():
            if st.log_file is None:
                continue
            chunk = st.log_file.read()
            if not chunk:
                continue
            data = st.partial + chunk
            *lines, st.partial = data.split(b"\n")
            quiet = st.replica.name in self.quiet
            for line in lines:
                text = line.decode("utf-8", "replace").rstrip("\r")
                if not (quiet and _ROUTINE.match(text)):
                    self._emit(st.replica.id, text)

    def _log_tail(self, st: State, n: int = 30) -> str:
        if st.proc is None:
            return ""
        lines = st.proc.log().splitlines()[-n:]
        return "\n".join(f"    {line}" for line in lines)

    # ---------------------------------------------------------------- stopping
    def _install_signals(self) -> dict:
        if threading.current_thread() is not threading.main_thread():
            return {}

        def on_signal(signum, _frame) -> None:
            self._signals += 1
            if self._signals > 1:
                self._kill_all()
            self.stop(signal.Signals(signum).name)

        previous = {}
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            previous[signum] = signal.signal(signum, on_signal)
        return previous

    def _kill_all(self) -> None:
        for st in self.states.values():
            if st.running:
                _signal_group(st.proc, signal.SIGKILL)

    def _shutdown(self) -> None:
        with self._lock:
            watch, session, self.watch, self._session = self.watch, self._session, None, None
        if watch is not None:
            watch.close()
        order = list(reversed(self.plan.services()))
        for name in order:
            group = [s for s in self.states.values() if s.replica.name == name and s.running]
            for st in group:
                st.proc.proc.send_signal(signal.SIGTERM)
            for st in group:
                st.proc.stop(timeout=st.replica.stop_grace)
                _signal_group(st.proc, signal.SIGKILL)  # anything it left behind in its group
                self._tail_logs(st)
                st.returncode = st.proc.returncode if st.returncode is None else st.returncode
        for st in self.states.values():
            st.next_start = None
            if st.proc is not None:
                st.proc.stop(timeout=1.0)
                if st.log_file is not None:
                    st.log_file.close()
                    st.log_file = None
                st.proc.cleanup()
        if session is not None:
            session.close()


def _signal_group(proc: ServiceProcess, signum: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signum)


def _describe(rc: int | None) -> str:
    if rc is None:
        return "running"
    if rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"signal {-rc}"
    return f"exit {rc}"
