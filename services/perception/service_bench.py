"""Latency of the running perception service: camera frame -> light state, LiDAR sweep -> tracks.

Starts a router, `paas simulator --camera [--lidar]` on a scenario, `paas perception` (the inputs
chosen) and the baseline pipeline as the lockstep agent, lets the session run `--seconds` of wall time
and reads, from the messages on the bus:

* `service`: the `latency` field of each ok LightObservations / TrackedObjects, the service's own wall
  time from the frame's arrival to its answer (queueing, pose wait, decode, recognition / detection);
* `end to end`: arrival of the frame at this process's subscriber to arrival of its answer (adds
  both Zenoh hops; both stamps from this process's clock);
* frames answered and frames the service dropped (newest frame wins), from the tick gaps.

Targets (issue 7): camera -> light state <= 15 ms, LiDAR -> tracks <= 60 ms (median), on our 2-core CPU,
with the simulator and the agent running on the same machine.
"""

from __future__ import annotations

import argparse
import json
import queue
import threading
import time

import msgspec
import numpy as np


class _Tick(msgspec.Struct):
    """Just the tick of a frame (the rest of its map is skipped by the decoder)."""

    tick: int


def _stats(xs) -> dict:
    if len(xs) == 0:
        return {"n": 0}
    a = np.asarray(xs, dtype=float) * 1e3
    return {
        "n": len(a),
        "median_ms": round(float(np.median(a)), 2),
        "p95_ms": round(float(np.percentile(a, 95)), 2),
        "max_ms": round(float(a.max()), 2),
    }


def run(
    scenario: str = "red_light_queue",
    seconds: float = 20.0,
    lidar: bool = True,
    camera: bool = True,
    *,
    split: bool = False,
    realtime: bool = False,
    settings: dict[str, str] | None = None,
) -> dict:
    """One configuration: `split` runs the two inputs in two perception processes (--no-camera / --no-lidar)."""
    from paas import bus
    from paas.launcher import ServiceProcess, paas_command, running_services
    from schemas import keys
    from schemas.camera import LightObservations
    from schemas.perception import TrackedObjects

    sid = "perc-bench"
    arrivals: dict[tuple[str, int], float] = {}
    answers: queue.Queue = queue.Queue()
    lock = threading.Lock()

    def frame_in(kind: str):
        def on(smp) -> None:
            now = time.perf_counter()
            msg = bus.decode(smp.payload.to_bytes(), _Tick)
            with lock:
                arrivals[(kind, msg.tick)] = now

        return on

    def answer(kind: str, type_):
        def on(smp) -> None:
            answers.put((kind, time.perf_counter(), bus.decode(smp.payload.to_bytes(), type_)))

        return on

    with running_services(planners=0) as stack:
        sess, ep = stack.session, stack.endpoint
        subs = []
        if camera:
            subs.append(sess.declare_subscriber(keys.session_camera(sid), frame_in("camera")))
            subs.append(
                sess.declare_subscriber(keys.session_light_observations(sid), answer("camera", LightObservations))
            )
        if lidar:
            subs.append(sess.declare_subscriber(keys.session_lidar(sid), frame_in("lidar")))
            subs.append(sess.declare_subscriber(keys.session_tracks(sid), answer("lidar", TrackedObjects)))
        sensors = [f for f, on in (("--camera", camera), ("--lidar", lidar)) if on]
        if split:
            sets = [("perc-cam", ["--no-lidar", "--camera"]), ("perc-lid", ["--lidar", "--no-camera"])]
        else:
            sets = [("perc-b", ["--lidar" if lidar else "--no-lidar", "--camera" if camera else "--no-camera"])]
        perceptions = {
            inst: ServiceProcess(
                f"perception-{inst}",
                paas_command("perception", "--session", sid, "--connect", ep, "--instance", inst, *switches),
                env={f"PAAS_PERCEPTION_{k.upper()}": v for k, v in (settings or {}).items()},
            )
            for inst, switches in sets
        }
        mode = ["--realtime"] if realtime else []
        sim = ServiceProcess(
            "simulator-bench",
            paas_command(
                "simulator",
                *("--scenario", f"scenarios/{scenario}.yaml", "--session", sid, "--connect", ep, *sensors, *mode),
            ),
        )
        procs = [*perceptions.values(), sim]
        try:
            for inst, proc in perceptions.items():
                stack.watch.wait_for(keys.alive("perception", inst), timeout=90.0, proc=proc)
            agent = ("--session", sid, "--connect", ep, "--agent", "baseline", "--ego-source", "ground_truth")
            procs.append(ServiceProcess("pipeline-bench", paas_command("pipeline", *agent)))
            time.sleep(seconds)
        finally:
            for p in reversed(procs):  # the simulator first: every frame it sent gets its chance to be answered
                p.stop(timeout=10.0)
            for s in subs:
                s.undeclare()
            for p in procs:
                p.cleanup()
    service: dict[str, list[float]] = {"camera": [], "lidar": []}
    e2e: dict[str, list[float]] = {"camera": [], "lidar": []}
    ticks: dict[str, list[int]] = {"camera": [], "lidar": []}
    errors = {"camera": 0, "lidar": 0}
    while not answers.empty():
        kind, t, msg = answers.get()
        if msg.status != "ok":
            errors[kind] += 1
            continue
        service[kind].append(msg.latency)
        ticks[kind].append(msg.tick)
        t0 = arrivals.get((kind, msg.tick))
        if t0 is not None:
            e2e[kind].append(t - t0)
    out = {}
    for kind, on in (("camera", camera), ("lidar", lidar)):
        if not on:
            continue
        sent = sum(1 for k, _ in arrivals if k == kind)
        out[kind] = {
            "frames_sent": sent,
            "answered": len(ticks[kind]),
            "errors": errors[kind],
            "service": _stats(service[kind]),
            "end_to_end": _stats(e2e[kind]),
        }
    inputs = ("|" if split else "+").join(k for k, on in (("camera", camera), ("lidar", lidar)) if on)
    mode = "realtime" if realtime else "lockstep"
    return {
        "scenario": scenario,
        "seconds": seconds,
        "inputs": inputs,
        "mode": mode,
        "settings": settings or {},
        "paths": out,
    }


def print_table(results: list[dict]) -> None:
    print(f"{'inputs':<14}{'sim':<10}{'path':<26}{'sent':>6}{'answered':>9}{'median ms':>11}{'p95 ms':>9}{'max ms':>9}")
    for r in results:
        inputs = r["inputs"]
        for kind, label in (("camera", "camera -> light state"), ("lidar", "LiDAR -> tracks")):
            if kind not in r["paths"]:
                continue
            v = r["paths"][kind]
            for what in ("service", "end_to_end"):
                s = v[what]
                if not s.get("n"):
                    continue
                name = f"{label} ({'svc' if what == 'service' else 'e2e'})"
                print(
                    f"{inputs:<14}{r['mode']:<10}{name:<26}{v['frames_sent']:>6}{v['answered']:>9}"
                    f"{s['median_ms']:>11.1f}{s['p95_ms']:>9.1f}{s['max_ms']:>9.1f}"
                )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="paas bench perception-service", description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true")
    p.add_argument("--scenario", default="red_light_queue")
    p.add_argument("--seconds", type=float, default=20.0, help="wall seconds of running session per configuration")
    p.add_argument(
        "--configs",
        nargs="*",
        default=["camera+lidar", "camera|lidar", "camera", "lidar"],
        help="input sets, one after the other: camera+lidar (one process), camera|lidar (two processes), camera, lidar",
    )
    p.add_argument(
        "--modes",
        nargs="*",
        default=["lockstep", "realtime"],
        help="simulator modes: lockstep (as fast as it can), realtime",
    )
    p.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="FIELD=VALUE",
        help="perception settings for the service processes, e.g. switch_interval_ms=0.5",
    )
    a = p.parse_args(argv)
    settings = dict(kv.split("=", 1) for kv in a.set)
    results = []
    for mode in a.modes:
        for c in a.configs:
            parts = set(c.replace("|", "+").split("+"))
            results.append(
                run(
                    a.scenario,
                    a.seconds,
                    lidar="lidar" in parts,
                    camera="camera" in parts,
                    split="|" in c,
                    realtime=mode == "realtime",
                    settings=settings,
                )
            )
    if a.json:
        print(json.dumps(results, indent=2))
    else:
        print_table(results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
