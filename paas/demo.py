"""`paas demo`: the main job on the embedded defaults.

Starts a Zenoh router and a planner as real processes on a free loopback port, sends the planner
example scenes over Zenoh (the standard benchmark scene, a red light, a slower lead, a parked car
with a free lane beside it, a boxed-in ego), prints each answer, drives the parked-car scene closed
loop through the service (every cycle a real query; the ego follows the plan), then runs one
simulator scenario on a CARLA town closed loop (simulator + pipeline + planner processes, lockstep)
and prints its Leaderboard scores. Everything is stopped cleanly at the end.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from paas.launcher import running_services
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


def scenario_run(stack, name: str = "red_light_queue", seed: int = 1) -> str:
    """One simulator scenario closed loop over Zenoh (simulator + pipeline processes), recorded, with its scores."""
    from services.simulator.evaluation import resolve, run_on_bus
    from services.simulator.scoring.report import format_table

    ((path, scenario),) = resolve([name])
    print(
        f"\n* closed-loop scenario {name} (seed {seed}) on {scenario.town}: simulator + pipeline + planner"
        " over Zenoh, lockstep ...",
        flush=True,
    )
    recording = Path(tempfile.gettempdir()) / f"paas-demo-{name}.mcap"
    m = run_on_bus(stack.endpoint, path, scenario, seed, "planner", timeout=300.0, record=(recording, stack.watch))
    counts = _channel_counts(recording)
    infr = ", ".join(f"{i.kind} at {i.stamp:.1f} s" for i in m.infractions) or "none"
    return (
        f"  {m.end}: route completion {m.route_completion:.1f} %, infraction penalty {m.infraction_penalty:.2f},"
        f" driving score {m.driving_score:.1f}; infractions: {infr}; {m.sim_time:.1f} s simulated in"
        f" {m.wall_time:.1f} s, {m.late_ticks} late ticks\n"
        + format_table([m])
        + f"\n  recording: {recording} ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))})"
    )


def _channel_counts(path: Path) -> dict[str, int]:
    """Messages per channel (last key part) of an MCAP file."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    stats, channels = summary.statistics, summary.channels
    for cid, n in stats.channel_message_counts.items():
        topic = channels[cid].topic.split("/", 3)[-1]
        counts[topic] = n
    return counts


def run(args: argparse.Namespace) -> int:
    print("PaaS demo: starting a Zenoh router and a planner (real processes on loopback) ...", flush=True)
    with running_services(planners=1) as stack:
        print(f"router at {stack.endpoint}; planner ready (liveliness token seen)\n", flush=True)
        with PlannerClient(connect=[stack.endpoint], timeout=5.0) as client:
            for title, req in scenes():
                t0 = time.perf_counter()
                reply = client.plan(req)
                print(describe(title, reply, (time.perf_counter() - t0) * 1e3), flush=True)
            print(closed_loop(client), flush=True)
        print(scenario_run(stack), flush=True)
    print("\nall services stopped cleanly.")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `demo` sub-command."""
    p = subparsers.add_parser("demo", help="start a router and a planner and show planner answers", description=__doc__)
    p.set_defaults(func=run)
