"""`paas bench faults`: kill the planner, the prediction service and the router during a closed-loop run.

The run is compose.yaml under the local runner (paas.runner.supervisor), one scenario. Once the
closed loop is going, each victim in turn gets SIGKILL; the runner restarts it (restart policy, back-off);
this benchmark measures, per fault, on the wall clock:

* restart: kill -> the runner launched a new process;
* back: kill -> the new process serves again (its liveliness token; for the router: its port accepts);
* reconnect: back -> its clients use it again - planner: the pipeline's next command planned by the
  planner; prediction: the next PredictionSet; router: every other service's liveliness token
  re-declared through it (the clients' Zenoh sessions reconnected), the worst one reported;
* resumed: kill -> the next command planned by the planner (the closed loop is whole again);
* during the outage (kill -> resumed), the agent commands the recording holds, by source: the
  pipeline's braking safe stops (why) versus planner trajectories.

Observations use a fresh Zenoh session per fault (so this probe's own reconnect does not count). At the
end: the simulator's scores (late ticks = lockstep ticks nobody answered in time), the runner's
restarts table, and whether anything crashed (a traceback in any log, a non-zero exit).
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from paas import bus
from paas.launcher import LivelinessWatch
from schemas import keys
from schemas.session import AgentCommand, PredictionSet

VICTIMS = ("planner", "prediction", "router")


@dataclasses.dataclass
class Fault:
    """What one kill did (seconds, wall clock; None: did not happen within the wait)."""

    victim: str
    killed_at: float  # time.time()
    restart_s: float | None = None
    back_s: float | None = None
    reconnect_s: float | None = None
    resumed_s: float | None = None
    clients: dict[str, float] = dataclasses.field(default_factory=dict)
    during: dict[str, int] = dataclasses.field(default_factory=dict)
    requests: int = 0  # plan requests while it was down (kill -> back)
    predicted: int = 0  # ... of them with prediction hypotheses
    last_predicted_s: float | None = None  # the last of those, s after the kill

    def row(self) -> str:
        def f(v: float | None) -> str:
            return f"{v:7.2f}" if v is not None else f"{'-':>7}"

        during = ", ".join(f"{n} {k}" for k, n in sorted(self.during.items(), key=lambda kv: -kv[1])) or "none"
        return f"{self.victim:<11} {f(self.restart_s)} {f(self.back_s)} {f(self.reconnect_s)} {f(self.resumed_s)}  {during}"


HEADER = f"{'killed':<11} {'restart':>7} {'back':>7} {'reconn.':>7} {'resumed':>7}  agent commands during the outage"


@dataclasses.dataclass
class FaultRun:
    faults: list[Fault]
    metrics: object | None
    restarts: list
    exit_codes: dict[str, int | None]
    tracebacks: int
    summary: str
    log: str


class _Probe:
    """A fresh observer session: liveliness tokens, agent commands from the planner, prediction sets."""

    def __init__(self, endpoint: str, session_id: str) -> None:
        self.session = bus.open_session([endpoint], connect_timeout=10.0)
        self.watch = LivelinessWatch(self.session)
        self.planned = threading.Event()
        self.predicted = threading.Event()
        self.t_planned: float | None = None
        self.t_predicted: float | None = None

        def on_cmd(cmd: AgentCommand) -> None:
            if cmd.source == "planner" and self.t_planned is None:
                self.t_planned = time.time()
                self.planned.set()

        def on_pred(_ps: PredictionSet) -> None:
            if self.t_predicted is None:
                self.t_predicted = time.time()
                self.predicted.set()

        self.subs = [
            bus.subscribe(self.session, keys.session_agent_trajectory(session_id), AgentCommand, on_cmd),
            bus.subscribe(self.session, keys.session_predictions(session_id), PredictionSet, on_pred),
        ]

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()
        self.watch.close()
        self.session.close()


def _port_open(endpoint: str) -> bool:
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex((host, int(port))) == 0


def _wait(pred, timeout: float, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step)
    return pred()


def _token(sup, rid: str) -> str | None:
    st = sup.states[rid]
    return st.token if st.running else None


def inject(sup, victim: str, session_id: str, *, wait: float = 20.0) -> Fault:
    """SIGKILL `victim` now and measure its way back (see the module doc)."""
    st = sup.states[victim]
    old_pid = st.proc.pid
    fault = Fault(victim, time.time())
    os.kill(old_pid, signal.SIGKILL)
    t0 = fault.killed_at
    if not _wait(lambda: st.running and st.proc.pid != old_pid, wait):
        return fault
    fault.restart_s = time.time() - t0
    endpoint = sup.plan.endpoint
    if victim == "router":
        if not _wait(lambda: _port_open(endpoint), wait):
            return fault
        fault.back_s = time.time() - t0
    probe = _Probe(endpoint, session_id)
    try:
        if victim == "router":
            others = [rid for rid in sup.states if rid != "router" and _token(sup, rid)]
            for rid in others:
                token = _token(sup, rid)
                if token is not None and _wait(lambda token=token: token in probe.watch.alive(), wait):
                    fault.clients[rid] = time.time() - t0 - fault.back_s
            fault.reconnect_s = max(fault.clients.values(), default=None)
        else:
            token = _token(sup, victim)
            if token is None or not _wait(lambda: token in probe.watch.alive(), wait):
                return fault
            fault.back_s = time.time() - t0
            event, attr = (probe.predicted, "t_predicted") if victim == "prediction" else (probe.planned, "t_planned")
            probe.planned.clear()
            probe.t_planned = None
            if event.wait(wait):
                fault.reconnect_s = getattr(probe, attr) - t0 - fault.back_s
        if probe.t_planned is None:
            probe.planned.wait(wait)
        if probe.t_planned is not None:
            fault.resumed_s = probe.t_planned - t0
    finally:
        probe.close()
    return fault


def run(
    *,
    compose_file: str = "compose.yaml",
    scenario: str = "red_light_queue",
    victims: tuple[str, ...] = VICTIMS,
    settle: float = 2.0,
    out_dir: str | None = None,
    timeout: float = 240.0,
    realtime: bool = True,
) -> FaultRun:
    """One recorded scenario run under the runner with `victims` killed in turn, `settle` s apart.

    `realtime` runs the simulator on the wall clock (as a car lives: nobody waits for a restarting
    service), so the scenario lasts its sim time whatever the faults; False keeps compose's lockstep.
    """
    import tempfile

    from paas.runner import cli, report
    from paas.runner.supervisor import Supervisor

    tmp = None
    if out_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="paas-faults-")
        out_dir = tmp.name
    args = argparse.Namespace(
        compose=compose_file, scenario=scenario, session=None, out=out_dir, services=None, scale=[]
    )
    plan, root, env = cli.build(args)
    if realtime:  # the simulator paces ticks on the wall clock and never waits: outages cost sim time
        replicas = [
            dataclasses.replace(r, environment={**r.environment, "PAAS_SIMULATOR_LOCKSTEP": "false"})
            if r.name == "simulator"
            else r
            for r in plan.replicas
        ]
        plan = dataclasses.replace(plan, replicas=replicas)
    for folder in plan.folders:
        folder.mkdir(parents=True, exist_ok=True)
    session_id = env["PAAS_SESSION"]
    log = io.StringIO()
    sup = Supervisor(plan, cwd=root, until="simulator", out=log)
    thread = threading.Thread(target=sup.run, name="up", daemon=True)
    thread.start()
    faults: list[Fault] = []
    try:
        if not _wait(lambda: sup.healthy("pipeline"), 120.0, 0.05):
            raise RuntimeError(f"the closed loop did not start:\n{log.getvalue()[-5000:]}")
        time.sleep(settle)
        for victim in victims:
            if not thread.is_alive():
                break
            faults.append(inject(sup, victim, session_id))
            time.sleep(settle)
        thread.join(timeout)
    finally:
        if thread.is_alive():
            sup.stop("fault benchmark timeout")
            thread.join(60.0)
    sim = plan.of("simulator")[0]
    results = sim.option("--results")
    metrics = report.read_metrics(results) if results and Path(results).exists() else None
    recording = next(r.argv[2] for r in plan.replicas if r.argv[1] == "record")
    rec = report.read_recording(recording, session_id) if Path(recording).exists() else None
    if rec is not None:
        for fault in faults:
            end = fault.killed_at + (fault.resumed_s or 0.0)
            counts: dict[str, int] = {}
            for t_ns, status, source, note in rec.command_log_times:
                if fault.killed_at <= t_ns / 1e9 <= end:
                    kind = report.command_kind(status, source, note)
                    counts[kind] = counts.get(kind, 0) + 1
            fault.during = counts
            back = fault.killed_at + (fault.back_s or 0.0)
            for t_ns, predicted in rec.request_log_times:
                if fault.killed_at <= t_ns / 1e9 <= back:
                    fault.requests += 1
                    if predicted:
                        fault.predicted += 1
                        fault.last_predicted_s = t_ns / 1e9 - fault.killed_at
    text = log.getvalue()
    summary = cli.summary(sup, plan, "simulator", session_id)
    codes = {rid: st.returncode for rid, st in sup.states.items()}
    if tmp is not None and rec is not None:
        tmp.cleanup()
    return FaultRun(faults, metrics, sup.restarts(), codes, text.count("Traceback"), summary, text)


def format_run(fr: FaultRun) -> str:
    lines = ["faults (s after the SIGKILL; reconn. = after back):", HEADER]
    lines += [f.row() for f in fr.faults]
    for f in fr.faults:
        if f.clients:
            lines.append(
                f"  {f.victim} restart: clients reconnected after "
                + ", ".join(f"{k} {v:.2f} s" for k, v in sorted(f.clients.items()))
            )
        if f.victim == "prediction":
            last = f"{f.last_predicted_s:.2f} s" if f.last_predicted_s is not None else "-"
            lines.append(
                f"  prediction down: {f.requests} plan requests, {f.predicted} with hypotheses (the last {last} after"
                " the kill: predictions older than max_prediction_age_s are dropped, obstacles go constant-velocity)"
            )
    lines.append(fr.summary)
    crashed = [f"{k} {v}" for k, v in fr.exit_codes.items() if v not in (0, -signal.SIGTERM, None)]
    lines.append(
        f"tracebacks in the logs: {fr.tracebacks}; final exit codes: "
        + ", ".join(f"{k} {v}" for k, v in fr.exit_codes.items())
        + (f"; NOT clean: {', '.join(crashed)}" if crashed else "")
    )
    if fr.tracebacks:
        i = fr.log.find("Traceback")
        lines.append("first traceback:\n" + fr.log[max(0, fr.log.rfind("\n", 0, i - 200)) : i + 2500])
    return "\n".join(lines)


def settle_text(settle: float) -> str:
    return f"{settle:g} s apart (SIGKILL each, in turn)"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="paas bench faults", description=__doc__)
    p.add_argument("--scenario", default="red_light_queue")
    p.add_argument("--compose", default="compose.yaml")
    p.add_argument("--settle", type=float, default=2.0, help="seconds between faults")
    p.add_argument("--victims", nargs="+", default=list(VICTIMS), choices=VICTIMS)
    p.add_argument("--lockstep", action="store_true", help="keep the simulator in lockstep (default: real time)")
    p.add_argument("--log", action="store_true", help="print the services' logs too")
    p.add_argument("--json", dest="json_out", help="write the measurements as JSON here")
    args = p.parse_args(argv)
    fr = run(
        compose_file=args.compose,
        scenario=args.scenario,
        victims=tuple(args.victims),
        settle=args.settle,
        realtime=not args.lockstep,
    )
    mode = "lockstep" if args.lockstep else "real time"
    print(f"scenario {args.scenario}, simulator in {mode}, faults {settle_text(args.settle)}")
    if args.log:
        print(fr.log)
    print(format_run(fr))
    if args.json_out:
        Path(args.json_out).write_text(json.dumps([dataclasses.asdict(f) for f in fr.faults], indent=2))
    ok = fr.metrics is not None and fr.tracebacks == 0 and all(f.resumed_s is not None for f in fr.faults)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
