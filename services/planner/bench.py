"""`paas bench planner`: planning-cycle speed on the standard scene, and the Zenoh round-trip overhead.

Rows: the standard scene (gently curved 125 m path, ego at 10 m/s, 4.5 x 1.8 m obstacles: parked,
moving along the lanes, one oncoming; 7 lateral offsets x 6 horizons x 9 speeds of velocity
keeping plus the other active modes; 50 steps of 0.1 s; every candidate fully checked against every
obstacle at every step) with 0, 10 and 50 obstacles, and a dense grid of about 1,500 candidates;
the 10-obstacle scene also cold (the reference line built every cycle, as for a client whose path
changes every cycle; the other rows reuse the cached line of their repeated request) and idle (12 ms of
sleep before each cycle, as in a closed loop). Then the round trip of real
queries through a Python router to a planner process, minus the planner's own compute time (`--round-trip-only`:
just that part; see docs/planner-performance.md).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

from services.planner.core.planner import Planner
from services.planner.memory import tune_allocator
from services.planner.scenarios import standard_request

IDLE_S = 0.012  # the idle row's pause before each cycle: a closed loop's planner waits ~12 ms between plans

ROWS = (
    ("standard, 0 obstacles", dict(n_obstacles=0), True, 0.0),
    ("standard, 10 obstacles", dict(n_obstacles=10), True, 0.0),
    ("standard, 10 obstacles, cold", dict(n_obstacles=10), False, 0.0),
    ("standard, 10 obstacles, idle", dict(n_obstacles=10), True, IDLE_S),
    ("standard, 50 obstacles", dict(n_obstacles=50), True, 0.0),
    ("dense grid, 10 obstacles", dict(n_obstacles=10, lateral=11, horizons=10, speeds=13), True, 0.0),
)
"""(scene, request builder arguments, warm, idle s). Warm rows repeat one request, so after the first cycle the
planner reuses the reference line it built (Planner's line cache: a client sending the same reference
path every cycle); the cold row plans with the cache off, building the line every cycle. The idle row
sleeps `IDLE_S` before each (timed) cycle, as a planner in the closed loop idles between plans: on a
virtual machine whose idle CPU is given away the same cycle then takes longer (caches and clocks start
cold), which is what the loop's replies report as their compute time."""


def cpu_model() -> str:
    """The CPU model name (Linux /proc/cpuinfo), else the platform's processor string."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q))


def bench_core(cycles: int, warmup: int = 5) -> list[dict]:
    """Time `Planner.plan` on each row's request; one dict per row (wall time, and the process CPU time)."""
    warm_planner, cold_planner = Planner(), Planner(line_cache=0)
    rows = []
    for name, kw, warm, idle in ROWS:
        planner = warm_planner if warm else cold_planner
        req = standard_request(**kw)
        for _ in range(warmup):
            planner.plan(req)
        times, cpu, reply = [], [], None
        for _ in range(cycles):
            if idle:
                time.sleep(idle)
            c0, t0 = time.process_time(), time.perf_counter()
            reply = planner.plan(req)
            times.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
        med, p95 = statistics.median(times), percentile(times, 95)
        stages = {k: round(v, 3) for k, v in reply.stats.stage_ms.items()}
        rows.append(
            {
                "scene": name,
                "reference_line": "cached" if warm else "built every cycle",
                "idle_before_ms": round(idle * 1e3, 1),
                "obstacles": len(req.obstacles),
                "candidates": reply.stats.candidates,
                "per_mode": reply.stats.per_mode,
                "median_ms": round(med, 3),
                "p95_ms": round(p95, 3),
                "p95_over_median": round(p95 / med, 2),
                "candidates_per_ms": round(reply.stats.candidates / med, 1),
                "min_ms": round(min(times), 3),
                "cpu_median_ms": round(statistics.median(cpu), 3),
                "status": reply.status,
                "mode": reply.mode,
                "stage_ms_last": stages,
            }
        )
    return rows


FLOOR_SERVICE, FLOOR_INSTANCE = "bench-floor", "floor"


def serve_floor(endpoint: str, wait_ms: float, reply_bytes: int) -> int:
    """The floor's server process: every query on keys.BENCH_FLOOR is answered with `reply_bytes` bytes after
    a busy wait of `wait_ms` (a planner replica that neither decodes, validates, plans nor encodes; the same
    `paas.bus.Served` queryable and session set-up). Runs until SIGTERM."""
    from paas import bus
    from schemas import keys

    reply = bytes(reply_bytes)

    def handle(_payload: bytes) -> bytes:
        end = time.perf_counter() + wait_ms / 1e3
        while time.perf_counter() < end:  # busy, as the planner's compute keeps its core busy
            pass
        return reply

    with bus.ServiceRuntime(FLOOR_SERVICE, FLOOR_INSTANCE, connect=[endpoint]) as rt:
        rt.serve(keys.BENCH_FLOOR, handle, lambda _exc: b"")
        rt.declare_alive()
        rt.wait()
    return 0


PLACEMENTS = ("free", "one-core", "one-core-client")
"""`free`: the scheduler places every process; `one-core`: the router and the planner (and the floor's
server) on one CPU (`PAAS_CPUS`: the lowest this process may use), the client free; `one-core-client`: the
client's threads on that CPU too while it asks."""


def placement_env(placement: str) -> dict[str, str]:
    """Extra environment of the router, planner and floor processes for `placement`."""
    from paas import placement as cpu_placement

    if placement not in PLACEMENTS:
        raise ValueError(f"placement {placement!r}: one of {', '.join(PLACEMENTS)}")
    if placement == "free":
        return {}
    return {cpu_placement.CPUS_ENV: str(min(cpu_placement.allowed_cpus()))}


class _RoundTripStack:
    """One placement's router, planner and floor processes, with the client's queriers and samples."""

    def __init__(self, stack: contextlib.ExitStack, placement: str, req, floor: bool) -> None:
        from paas import bus
        from paas import placement as cpu_placement
        from paas.launcher import ServiceProcess, paas_command, running_services
        from schemas import keys
        from services.planner.client import PlannerClient

        env = placement_env(placement)
        self.placement, self.env, self.req = placement, env, req
        self.all_cpus = cpu_placement.allowed_cpus()
        self.client_cpus = (
            cpu_placement.parse_cpus(env[cpu_placement.CPUS_ENV]) if placement.endswith("client") else None
        )
        services = stack.enter_context(running_services(planners=1, env=env))
        self.client = stack.enter_context(PlannerClient(connect=[services.endpoint], timeout=5.0))
        warm = [self.client.plan(req).stats.compute_ms for _ in range(20)]
        self.payload = bus.encode(req)
        self.reply_bytes = len(self.client.plan_raw(self.payload))
        self.floor_querier = None
        self.wait_ms = statistics.median(warm)
        if floor:
            # The floor waits as long as the planner computes and answers as many bytes: what is left of the
            # round trip is Zenoh's (two hops through the router, the wake-ups) and the adapters'.
            proc = ServiceProcess(
                f"bench-floor-{placement}",
                paas_command(
                    "bench",
                    "planner",
                    "--serve-floor",
                    services.endpoint,
                    "--floor-wait-ms",
                    f"{self.wait_ms:.3f}",
                    "--floor-reply-bytes",
                    str(self.reply_bytes),
                ),
                env=env,
            )
            stack.callback(proc.cleanup)
            stack.callback(proc.stop)
            services.watch.wait_for(keys.alive(FLOOR_SERVICE, FLOOR_INSTANCE), timeout=15.0, proc=proc)
            self.floor_querier = bus.FirstReplyQuerier(self.client.session, keys.BENCH_FLOOR, timeout=5.0)
            stack.callback(self.floor_querier.undeclare)
            for _ in range(20):
                self.floor_querier.ask(self.payload)
        self.rtt, self.compute, self.enc, self.dec, self.floor_rtt = [], [], [], [], []

    def run_block(self, n: int) -> None:
        """`n` planner queries, then `n` floor queries (the same machine state for both)."""
        from paas import placement as cpu_placement

        if self.client_cpus is not None:
            cpu_placement.pin(self.client_cpus)  # every thread of this process: ours and Zenoh's
        try:
            self._ask(n)
        finally:
            if self.client_cpus is not None:
                cpu_placement.pin(self.all_cpus)

    def _ask(self, n: int) -> None:
        from paas import bus
        from schemas.planner import PlanReply

        for _ in range(n):
            t0 = time.perf_counter()
            payload = bus.encode(self.req)
            t1 = time.perf_counter()
            raw = self.client.plan_raw(payload)
            t2 = time.perf_counter()
            reply = bus.decode(raw, PlanReply)
            t3 = time.perf_counter()
            self.rtt.append((t3 - t0) * 1e3)
            self.enc.append((t1 - t0) * 1e3)
            self.dec.append((t3 - t2) * 1e3)
            self.compute.append(reply.stats.compute_ms)
        if self.floor_querier is not None:
            for _ in range(n):
                t0 = time.perf_counter()
                self.floor_querier.ask(self.payload)
                self.floor_rtt.append((time.perf_counter() - t0) * 1e3)

    def summary(self) -> dict:
        from paas import placement as cpu_placement

        overhead = np.asarray(self.rtt) - np.asarray(self.compute)
        floor_part = {}
        if self.floor_rtt:
            floor_over = np.asarray(self.floor_rtt) - self.wait_ms
            floor_part = {
                "floor_wait_ms": round(self.wait_ms, 3),
                "floor_overhead_p10_ms": round(percentile(floor_over, 10), 3),
                "floor_overhead_p50_ms": round(percentile(floor_over, 50), 3),
                "floor_overhead_p90_ms": round(percentile(floor_over, 90), 3),
                "floor_overhead_p99_ms": round(percentile(floor_over, 99), 3),
            }
        return {
            "placement": self.placement,
            "cpus": self.env.get(cpu_placement.CPUS_ENV, ""),
            "queries": len(self.rtt),
            "request_bytes": len(self.payload),
            "reply_bytes": self.reply_bytes,
            "round_trip_p50_ms": round(percentile(self.rtt, 50), 3),
            "round_trip_p99_ms": round(percentile(self.rtt, 99), 3),
            "compute_p50_ms": round(percentile(self.compute, 50), 3),
            "overhead_p10_ms": round(percentile(overhead, 10), 3),
            "overhead_p50_ms": round(percentile(overhead, 50), 3),
            "overhead_p90_ms": round(percentile(overhead, 90), 3),
            "overhead_p99_ms": round(percentile(overhead, 99), 3),
            "client_encode_p50_ms": round(percentile(self.enc, 50), 3),
            "client_decode_p50_ms": round(percentile(self.dec, 50), 3),
            "load_average_1min": round(os.getloadavg()[0], 2),
            **floor_part,
        }


def bench_round_trip(
    queries: int, *, floor: bool = True, block: int = 50, placements: tuple[str, ...] = ("free",)
) -> list[dict]:
    """Round trip of real queries router -> planner process -> client, minus the planner's compute; one
    result per placement (`PLACEMENTS`), each with its own router, planner and floor processes.

    `compute_ms` is the planner's own time from receipt of the payload to the plan (request decode and
    validation included; the reply's encoding, ~0.03 ms, not). The round trip is split into the client's
    request encoding, the query (transport both ways through the router, the adapter, the planner), and
    the client's reply decoding; the overhead is round trip - compute_ms. The placements' stacks run at
    once (the idle ones wait on their sockets) and take blocks of queries in turn, so that all see the same
    machine state."""
    req = standard_request(10)
    with contextlib.ExitStack() as stack:
        runs = [_RoundTripStack(stack, placement, req, floor) for placement in placements]
        done = 0
        while done < queries:
            n = min(block, queries - done)
            for run in runs:
                run.run_block(n)
            done += n
        return [run.summary() for run in runs]


def print_table(result: dict, out=sys.stdout) -> None:
    cycles = f", {result['cycles']} cycles" if result.get("core") else ""
    print(f"PaaS planner benchmark - CPU: {result['cpu']} ({result['cores']} cores){cycles}", file=out)
    if result.get("core"):
        print_core(result, out)
    runs = result.get("round_trip") or []
    if runs:
        print_round_trip(runs, out)


PLACEMENT_LABELS = {
    "free": "free (the scheduler's)",
    "one-core": "router + planner on CPU {cpus}",
    "one-core-client": "router + planner + client, CPU {cpus}",
}


def print_round_trip(runs: list[dict], out=sys.stdout) -> None:
    """One row per placement: round trip, compute, overhead (round trip - compute) and Zenoh's floor (ms)."""
    first = runs[0]
    print(
        f"Zenoh round trip, {first['queries']} queries per placement via a Python router ({first['request_bytes']} B"
        f" request, {first['reply_bytes']} B reply; load average {first['load_average_1min']:.1f}); overhead ="
        " round trip - compute (compute: receipt to plan, request decode included, reply encode ~0.04 ms not); floor"
        " = the same router and sizes, a server that only busy-waits the planner's median compute",
        file=out,
    )
    head = (
        f"{'placement':<34}{'rtt p50':>8}{'rtt p99':>8}{'compute':>8}{'overhead p50 (p10-p90)':>24}{'p99':>6}"
        f"{'floor p50 (p10-p90)':>21}{'p99':>6}{'planner share':>14}"
    )
    print(head, file=out)
    print("-" * len(head), file=out)
    for rt in runs:
        label = PLACEMENT_LABELS.get(rt["placement"], rt["placement"]).format(cpus=rt.get("cpus", ""))
        over = f"{rt['overhead_p50_ms']:.2f} ({rt['overhead_p10_ms']:.2f}-{rt['overhead_p90_ms']:.2f})"
        line = (
            f"{label:<34}{rt['round_trip_p50_ms']:>8.2f}{rt['round_trip_p99_ms']:>8.2f}{rt['compute_p50_ms']:>8.2f}"
            f"{over:>24}{rt['overhead_p99_ms']:>6.2f}"
        )
        if "floor_overhead_p50_ms" in rt:
            floor = f"{rt['floor_overhead_p50_ms']:.2f} ({rt['floor_overhead_p10_ms']:.2f}-{rt['floor_overhead_p90_ms']:.2f})"
            share = rt["overhead_p50_ms"] - rt["floor_overhead_p50_ms"]
            line += f"{floor:>21}{rt['floor_overhead_p99_ms']:>6.2f}{share:>14.2f}"
        print(line, file=out)
    print(
        f"client encode {first['client_encode_p50_ms']:.3f} ms, decode {first['client_decode_p50_ms']:.3f} ms (p50);"
        " target: overhead p50 <= 1 ms",
        file=out,
    )


def print_core(result: dict, out=sys.stdout) -> None:
    head = (
        f"{'scene':<30}{'cands':>6}  {'per mode':<28}{'median ms':>10}{'p95 ms':>8}{'p95/med':>8}{'cand/ms':>9}"
        f"{'min ms':>8}{'cpu ms':>8}"
    )
    print(head, file=out)
    print("-" * len(head), file=out)
    for r in result["core"]:
        modes = ", ".join(f"{k.replace('velocity_keeping', 'vk')} {v}" for k, v in sorted(r["per_mode"].items()))
        print(
            f"{r['scene']:<30}{r['candidates']:>6}  {modes:<28}{r['median_ms']:>10.2f}{r['p95_ms']:>8.2f}"
            f"{r['p95_over_median']:>8.2f}{r['candidates_per_ms']:>9.1f}{r['min_ms']:>8.2f}{r['cpu_median_ms']:>8.2f}",
            file=out,
        )
    std = next(r for r in result["core"] if r["scene"] == "standard, 10 obstacles")
    print(f"stage times of the standard scene (ms, last cycle): {std['stage_ms_last']}", file=out)
    print(
        "warm rows reuse the cached reference line of the repeated request; the cold row builds it every cycle;"
        f" the idle row sleeps {IDLE_S * 1e3:.0f} ms before each cycle (as between a closed loop's plans);"
        " cpu ms = median process CPU time per cycle",
        file=out,
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="paas bench planner", description=__doc__)
    ap.add_argument("--json", action="store_true", help="print machine-readable JSON instead of the table")
    ap.add_argument("--cycles", type=int, default=200, help="planning cycles per row (default 200)")
    ap.add_argument("--queries", type=int, default=300, help="round-trip queries (default 300)")
    only = ap.add_mutually_exclusive_group()
    only.add_argument("--no-round-trip", action="store_true", help="skip the Zenoh round-trip measurement")
    only.add_argument("--round-trip-only", action="store_true", help="only the Zenoh round-trip measurement")
    ap.add_argument("--no-floor", action="store_true", help="skip the Zenoh floor beside the round trip")
    ap.add_argument(
        "--placement",
        choices=("both", *PLACEMENTS),
        default="both",
        help="round trip with the router and planner placed freely, on one CPU, or both side by side (default)",
    )
    ap.add_argument("--serve-floor", metavar="ENDPOINT", help=argparse.SUPPRESS)  # the floor's own process
    ap.add_argument("--floor-wait-ms", type=float, default=0.0, help=argparse.SUPPRESS)
    ap.add_argument("--floor-reply-bytes", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.serve_floor:
        return serve_floor(args.serve_floor, args.floor_wait_ms, args.floor_reply_bytes)
    tune_allocator()
    result = {"cpu": cpu_model(), "cores": os.cpu_count(), "cycles": args.cycles}
    result["core"] = [] if args.round_trip_only else bench_core(args.cycles)
    if not args.no_round_trip:
        placements = PLACEMENTS if args.placement == "both" else (args.placement,)
        result["round_trip"] = bench_round_trip(args.queries, floor=not args.no_floor, placements=placements)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print_table(result)
    return 0
