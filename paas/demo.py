"""`paas demo` (`make demo`): the whole deployment of compose.yaml under the local runner (`paas up`).

The runner starts the router, planner, recorder, simulator (with LiDAR and camera), prediction,
localization, perception and pipeline as real processes on a free loopback port, in compose's
dependency order, each once healthy (liveliness token). The simulator runs one scenario on a CARLA
town closed loop (lockstep), the agent driving on the estimated ego state, tracked objects and the
camera's light states, recorded to MCAP. Beside it the
demo sends the planner example scenes over Zenoh (the standard benchmark scene, a red light, a slower
lead, a parked car with a free lane beside it, a boxed-in ego), prints each answer and drives the
parked-car scene closed loop through the service (every cycle a real query; the ego follows the plan).
At the end: the scenario's Leaderboard scores, the recording's path and channels; everything stopped.
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np

from services.planner.client import PlannerClient
from services.planner.scenarios import rollout, standard_request, straight_request, vehicle

PATH_X = np.arange(0.0, 151.0)
PATH_Y = np.zeros_like(PATH_X)


def scenes():
    """(title, request) of the example queries."""
    return [
        ("standard benchmark scene (10 obstacles)", standard_request(10, request_id="demo-standard")),
        ("red light 35 m ahead", straight_request(v=10.0, stops=[(42.25, 0.0, "red_light")], request_id="demo-red")),
        (
            "slower lead (6 m/s) 25 m ahead, single lane",
            straight_request(
                v=10.0, obstacles=[vehicle(PATH_X, PATH_Y, 35.0, 0.0, 6.0, "lead")], left=1.75, request_id="demo-follow"
            ),
        ),
        (
            "parked car in the lane, free lane to the left",
            straight_request(
                v=8.0, obstacles=[vehicle(PATH_X, PATH_Y, 40.0, 0.0, 0.0, "parked")], left=5.25, request_id="demo-pass"
            ),
        ),
        (
            "boxed in: both lanes blocked 8 m ahead",
            straight_request(
                v=10.0,
                obstacles=[vehicle(PATH_X, PATH_Y, 13.0, d, 0.0, f"block{d:g}") for d in (0, 3.5)],
                left=5.25,
                request_id="demo-boxed",
            ),
        ),
    ]


def describe(title: str, reply, rtt_ms: float) -> str:
    tr = reply.trajectory
    st = reply.stats
    top = sorted(((n, r) for r, n in st.rejected.items() if ":" not in r), reverse=True)[:3]
    lines = [
        f"* {title}",
        f"  status {reply.status}, mode {reply.mode}; {st.candidates} candidates ({', '.join(f'{k} {v}' for k, v in st.per_mode.items())}),"
        f" {st.feasible} feasible, {st.collision_free} collision-free",
        f"  rejected most for: {', '.join(f'{r} {n}' for n, r in top) or 'nothing'}",
        f"  compute {st.compute_ms:.1f} ms, round trip {rtt_ms:.1f} ms, served by {reply.served_by}",
    ]
    if tr is not None:
        idx = [i for i in range(0, len(tr.t), 10)]
        lines.append("  speed  " + "  ".join(f"t={tr.t[i]:.0f}s {tr.v[i]:.1f}" for i in idx))
        lines.append(f"  ends at x={tr.x[-1]:.1f} y={tr.y[-1]:.2f} m after {tr.t[-1]:.1f} s")
    return "\n".join(lines)


class _TimedClient:
    """A PlannerClient whose `plan` also records each round trip (ms)."""

    def __init__(self, client: PlannerClient):
        self.client, self.rtt_ms = client, []

    def plan(self, request):
        t0 = time.perf_counter()
        reply = self.client.plan(request)
        self.rtt_ms.append((time.perf_counter() - t0) * 1e3)
        return reply


def closed_loop(client: PlannerClient, steps: int = 70) -> str:
    """Drive the parked-car scene through the service: replan every 0.1 s, follow the plan."""
    req = straight_request(
        v=8.0, obstacles=[vehicle(PATH_X, PATH_Y, 40.0, 0.0, 0.0, "parked")], left=5.25, request_id="demo-loop"
    )
    timed = _TimedClient(client)
    hist = rollout(timed, req, steps)
    ob = req.obstacles[0]
    clearance = min(float(np.hypot(r.ego.x - ob.x, r.ego.y - ob.y)) for r, _ in hist)
    modes = sorted({rep.mode for _, rep in hist})
    ok = sum(rep.status == "ok" for _, rep in hist)
    e = hist[-1][0].ego
    return (
        f"* closed loop over Zenoh, parked car at x=40 m: {steps} cycles, {ok} ok, modes {modes}\n"
        f"  the ego passed it: now at x={e.x:.1f} y={e.y:.2f} m, {e.v:.1f} m/s; closest centre distance"
        f" {clearance:.2f} m; round trip p50 {np.median(timed.rtt_ms):.1f} ms"
    )


def examples(endpoint: str) -> str:
    """The example scenes, then the parked-car closed loop, against the running planner."""
    out = []
    with PlannerClient(connect=[endpoint], timeout=5.0) as client:
        for title, req in scenes():
            t0 = time.perf_counter()
            reply = client.plan(req)
            out.append(describe(title, reply, (time.perf_counter() - t0) * 1e3))
        out.append(closed_loop(client))
    return "\n".join(out)


def run(args: argparse.Namespace) -> int:
    from paas.runner import cli
    from paas.runner.supervisor import Supervisor

    up = argparse.Namespace(
        compose=args.compose, scenario=args.scenario, session=None, out=args.out, services=None, scale=[]
    )
    plan, root, env = cli.build(up)
    for folder in plan.folders:
        folder.mkdir(parents=True, exist_ok=True)
    session = env["PAAS_SESSION"]
    print(
        f"PaaS demo: `paas up` runs compose.yaml as local processes ({', '.join(r.id for r in plan.replicas)}),"
        f" bus {plan.endpoint}; session {session}, scenario {env.get('PAAS_SCENARIO', 'red_light_queue')}."
        "\nWhile the scenario drives closed loop, example scenes are sent to the same planner over Zenoh.\n",
        flush=True,
    )
    sup = Supervisor(plan, cwd=root, until="simulator", quiet=set(plan.services()))
    failure: list[BaseException] = []

    def client() -> None:
        try:
            while not sup.healthy("planner"):
                if sup.wait_stopping(0.05):
                    return
            sup.emit("demo", "planner healthy (liveliness token seen); example queries:")
            sup.emit("demo", examples(plan.endpoint))
        except BaseException as exc:  # reported below, the demo fails
            failure.append(exc)
            sup.emit("demo", f"example queries failed: {type(exc).__name__}: {exc}")

    worker = threading.Thread(target=client, name="demo-client", daemon=True)
    worker.start()
    code = sup.run()
    worker.join(timeout=30.0)
    print(cli.summary(sup, plan, "simulator", session), flush=True)
    if code == 0 and not failure and not sup.error:
        print("\nall services stopped cleanly.")
        return 0
    print(f"\ndemo failed (exit {code}){': ' + sup.error.splitlines()[0] if sup.error else ''}")
    return code or 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `demo` sub-command."""
    p = subparsers.add_parser(
        "demo", help="run compose.yaml locally (paas up): one scenario, example planner answers", description=__doc__
    )
    p.add_argument("--scenario", default="red_light_queue", help="scenario name (default red_light_queue)")
    p.add_argument("--compose", default=None, help="compose file (default ./compose.yaml)")
    p.add_argument("--out", default=None, help="folder for the recording and results (default: compose's ./out)")
    p.set_defaults(func=run)
