"""`paas up` with real processes: start order, health, restart after kill -9, clean Ctrl-C, faults survived."""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from paas import bus
from paas.runner import faults
from tests.support.processes import REPO, child_env, paas_command

COMPOSE = """
x-svc: &svc
  restart: unless-stopped
  stop_grace_period: 5s
services:
  router:
    <<: *svc
    command: ["paas", "router", "--listen", "tcp/0.0.0.0:7447", "--log-level", "warning"]
    healthcheck: {test: ["CMD", "paas", "health", "router", "--connect", "tcp/127.0.0.1:7447"]}
  planner:
    <<: *svc
    command: ["paas", "planner", "--connect", "tcp/router:7447"]
    depends_on: {router: {condition: service_healthy}}
    healthcheck: {test: ["CMD", "paas", "health", "planner", "--local", "--connect", "tcp/router:7447"]}
"""


class Runner:
    """`paas up` as a child process, its stdout read line by line."""

    def __init__(self, *args: str, cwd: Path) -> None:
        self.proc = subprocess.Popen(
            paas_command("up", *args),
            cwd=cwd,
            env=child_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            self._q.put(line.rstrip("\n"))

    def expect(self, pattern: str, timeout: float = 30.0) -> re.Match:
        deadline = time.monotonic() + timeout
        rx = re.compile(pattern)
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                break
            m = rx.search(line)
            if m:
                return m
        raise AssertionError(f"no line matching {pattern!r} within {timeout} s:\n" + "\n".join(self.lines[-60:]))

    def text(self) -> str:
        return "\n".join(self.lines)


def alive(pid: int) -> bool:
    """The process exists and is not a zombie waiting to be reaped."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.contract
@pytest.mark.timeout(90)
def test_start_order_restart_after_kill_and_clean_ctrl_c(tmp_path: Path):
    (tmp_path / "compose.yaml").write_text(COMPOSE)
    up = Runner("--until", "none", "--scale", "planner=2", cwd=tmp_path)
    try:
        router = up.expect(r"started router \(pid (\d+)\): paas router --listen (tcp/127\.0\.0\.1:\d+)")
        endpoint = router[2]
        up.expect(r"router healthy after")
        p1 = int(up.expect(r"started planner-1 \(pid (\d+)\)")[1])
        p2 = int(up.expect(r"started planner-2 \(pid (\d+)\)")[1])
        up.expect(r"planner-\d healthy after")
        up.expect(r"planner-\d healthy after")
        text = up.text()
        assert text.index("router healthy") < text.index("started planner-1"), "planners wait for a healthy router"

        # kill -9 one replica: the runner restarts it and its new liveliness token appears
        os.kill(p1, signal.SIGKILL)
        up.expect(r"planner-1 exited \(killed by SIGKILL\).*restart in 0\.10 s", timeout=10)
        new = int(up.expect(r"restarted planner-1 \(pid (\d+)\)", timeout=10)[1])
        assert new != p1
        up.expect(r"planner-1 healthy after", timeout=30)
        with bus.open_session([endpoint]) as session:
            instances = bus.alive_instances(session, "planner", timeout=2.0)
        assert f"{bus.default_instance_prefix()}{new}" in instances, instances
        assert f"{bus.default_instance_prefix()}{p1}" not in instances, "the killed replica's token is gone"
        assert f"{bus.default_instance_prefix()}{p2}" in instances
        router_pid = int(router[1])
        children = [router_pid, new, p2]
        assert all(alive(pid) for pid in children)

        # Ctrl-C: everything stops, dependents first, nothing left behind
        up.proc.send_signal(signal.SIGINT)
        assert up.proc.wait(timeout=30) == 0, up.text()[-3000:]
    finally:
        if up.proc.poll() is None:
            up.proc.kill()
    time.sleep(0.2)
    text = up.text()
    assert "stopping (SIGINT)" in text
    assert not [pid for pid in children if alive(pid)], "orphaned service processes"
    assert "restarts (s since start):" in text and re.search(r"planner-1\s+-9", text), text[-1500:]


@pytest.mark.contract
@pytest.mark.timeout(150)
def test_faults_planner_prediction_router_are_survived(tmp_path: Path):
    """Short form of `paas bench faults`: each victim killed once during a closed-loop run."""
    fr = faults.run(
        compose_file=str(REPO / "compose.yaml"), scenario="red_light_queue", settle=1.0, out_dir=str(tmp_path)
    )
    report = faults.format_run(fr)
    by = {f.victim: f for f in fr.faults}
    assert set(by) == {"planner", "prediction", "router"}, report
    for f in fr.faults:
        assert f.restart_s is not None and f.restart_s < 1.0, f"{f.victim} restarted by the runner at once\n{report}"
        assert f.back_s is not None, f"{f.victim} came back\n{report}"
        assert f.reconnect_s is not None and f.reconnect_s <= 2.0, f"{f.victim}: clients back within 2 s\n{report}"
        assert f.resumed_s is not None, f"{f.victim}: the planner drives again\n{report}"
    # while the planner is down the pipeline brakes instead of going silent or acting on old plans
    planner_out = by["planner"].during
    assert sum(n for k, n in planner_out.items() if k.startswith("safe stop (planner")) >= 5, report
    # while the prediction service is down, stale predictions are dropped (not acted on)
    pred = by["prediction"]
    assert pred.requests > 0 and (pred.last_predicted_s is None or pred.last_predicted_s < 0.5), report
    # the run finished, its results note the outages, nothing crashed
    assert fr.metrics is not None and fr.metrics.end != "running", report
    assert fr.tracebacks == 0, fr.log[-5000:]
    assert [r.id for r in fr.restarts] == ["planner", "prediction", "router"], report
    assert all(r.down_s is not None for r in fr.restarts), report
    assert "restarts (s since start):" in fr.summary and "safe stops by the pipeline" in fr.summary
    assert fr.exit_codes["simulator"] == 0, report
