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


def bench_round_trip(queries: int, *, floor: bool = True, block: int = 50) -> dict:
    """Round trip of real queries router -> planner process -> client, minus the planner's compute.

    `compute_ms` is the planner's own time from receipt of the payload to the plan (request decode and
    validation included; the reply's encoding, ~0.03 ms, not). The round trip is split into the client's
    request encoding, the query (transport both ways through the router, the adapter, the planner), and
    the client's reply decoding; the overhead is round trip - compute_ms."""
    from paas import bus
    from paas.launcher import ServiceProcess, paas_command, running_services
    from schemas import keys
    from schemas.planner import PlanReply
    from services.planner.client import PlannerClient

    req = standard_request(10)
    with running_services(planners=1) as stack, PlannerClient(connect=[stack.endpoint], timeout=5.0) as client:
        warm = [client.plan(req).stats.compute_ms for _ in range(20)]
        payload = bus.encode(req)
        raw = client.plan_raw(payload)
        floor_proc = floor_querier = None
        if floor:
            # The floor waits as long as the planner computes and answers as many bytes: what is left of the
            # round trip is Zenoh's (two hops through the router, the wake-ups) and the adapters'.
            wait_ms = statistics.median(warm)
            floor_proc = ServiceProcess(
                "bench-floor",
                paas_command(
                    "bench",
                    "planner",
                    "--serve-floor",
                    stack.endpoint,
                    "--floor-wait-ms",
                    f"{wait_ms:.3f}",
                    "--floor-reply-bytes",
                    str(len(raw)),
                ),
            )
            stack.watch.wait_for(keys.alive(FLOOR_SERVICE, FLOOR_INSTANCE), timeout=15.0, proc=floor_proc)
            floor_querier = bus.FirstReplyQuerier(client.session, keys.BENCH_FLOOR, timeout=5.0)
            for _ in range(20):
                floor_querier.ask(payload)
        rtt, compute, enc, dec, floor_rtt = [], [], [], [], []
        try:
            done = 0
            while done < queries:  # blocks of planner and floor queries in turn: the same machine state
                for _ in range(min(block, queries - done)):
                    t0 = time.perf_counter()
                    payload = bus.encode(req)
                    t1 = time.perf_counter()
                    raw = client.plan_raw(payload)
                    t2 = time.perf_counter()
                    reply = bus.decode(raw, PlanReply)
                    t3 = time.perf_counter()
                    rtt.append((t3 - t0) * 1e3)
                    enc.append((t1 - t0) * 1e3)
                    dec.append((t3 - t2) * 1e3)
                    compute.append(reply.stats.compute_ms)
                if floor_querier is not None:
                    for _ in range(min(block, queries - done)):
                        t0 = time.perf_counter()
                        floor_querier.ask(payload)
                        floor_rtt.append((time.perf_counter() - t0) * 1e3)
                done += min(block, queries - done)
        finally:
            if floor_querier is not None:
                floor_querier.undeclare()
            if floor_proc is not None:
                floor_proc.stop()
                floor_proc.cleanup()
    overhead = np.asarray(rtt) - np.asarray(compute)
    floor_part = {}
    if floor_rtt:
        floor_over = np.asarray(floor_rtt) - wait_ms
        floor_part = {
            "floor_wait_ms": round(wait_ms, 3),
            "floor_overhead_p10_ms": round(percentile(floor_over, 10), 3),
            "floor_overhead_p50_ms": round(percentile(floor_over, 50), 3),
            "floor_overhead_p90_ms": round(percentile(floor_over, 90), 3),
            "floor_overhead_p99_ms": round(percentile(floor_over, 99), 3),
        }
    return {
        "queries": queries,
        "request_bytes": len(payload),
        "reply_bytes": len(raw),
        "round_trip_p50_ms": round(percentile(rtt, 50), 3),
        "round_trip_p99_ms": round(percentile(rtt, 99), 3),
        "compute_p50_ms": round(percentile(compute, 50), 3),
        "overhead_p10_ms": round(percentile(overhead, 10), 3),
        "overhead_p50_ms": round(percentile(overhead, 50), 3),
        "overhead_p90_ms": round(percentile(overhead, 90), 3),
        "overhead_p99_ms": round(percentile(overhead, 99), 3),
        "client_encode_p50_ms": round(percentile(enc, 50), 3),
        "client_decode_p50_ms": round(percentile(dec, 50), 3),
        "load_average_1min": round(os.getloadavg()[0], 2),
        **floor_part,
    }


def print_table(result: dict, out=sys.stdout) -> None:
    cycles = f", {result['cycles']} cycles" if result.get("core") else ""
    print(f"PaaS planner benchmark - CPU: {result['cpu']} ({result['cores']} cores){cycles}", file=out)
    if result.get("core"):
        print_core(result, out)
    rt = result.get("round_trip")
    if rt:
        print(
            f"Zenoh round trip ({rt['queries']} queries via a Python router): p50 {rt['round_trip_p50_ms']:.2f} ms,"
            f" p99 {rt['round_trip_p99_ms']:.2f} ms; overhead (round trip - compute) p50 {rt['overhead_p50_ms']:.2f}"
            f" ms (p10 {rt['overhead_p10_ms']:.2f}, p90 {rt['overhead_p90_ms']:.2f}), p99 {rt['overhead_p99_ms']:.2f}"
            f" ms (client encode {rt['client_encode_p50_ms']:.3f} ms, decode {rt['client_decode_p50_ms']:.3f} ms;"
            f" {rt['request_bytes']} B request, {rt['reply_bytes']} B reply; load average"
            f" {rt['load_average_1min']:.1f}); compute = receipt to plan, request decode included, reply encode"
            " (~0.04 ms) not",
            file=out,
        )
        if "floor_overhead_p50_ms" in rt:
            print(
                f"Zenoh floor (the same router, request and reply sizes; a server that only busy-waits"
                f" {rt['floor_wait_ms']:.2f} ms, the planner's median compute): overhead p50"
                f" {rt['floor_overhead_p50_ms']:.2f} ms (p10 {rt['floor_overhead_p10_ms']:.2f}, p90"
                f" {rt['floor_overhead_p90_ms']:.2f}), p99 {rt['floor_overhead_p99_ms']:.2f} ms; the planner's own share"
                f" of the overhead p50: {rt['overhead_p50_ms'] - rt['floor_overhead_p50_ms']:.2f} ms",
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
        result["round_trip"] = bench_round_trip(args.queries, floor=not args.no_floor)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print_table(result)
    return 0
