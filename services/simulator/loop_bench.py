"""`paas bench loop`: where a lockstep tick goes over Zenoh, from a recording of the closed loop.

    paas bench loop [SCENARIO ...] [--seed 1] [--json] [--keep DIR]
    paas bench loop --recording SESSION.mcap [--json]       # analyse an existing recording

Runs each scenario over the bus (router, simulator, pipeline, planner, localization and prediction as
processes; true objects and lights, estimated ego) with a recorder, then reads the recording: for each
tick, the receipt time of its ground truth is the origin, and the first localization estimate, prediction
set, plan request, plan reply and agent command after it, and the next tick's ground truth, are timed from
there (ms, the recorder's receive clock). Planned ticks (a plan request was sent) and held ticks (the
pipeline holds the last plan: in lockstep the plan's command announced it, `hold_ticks`, and none is sent
for them, so their command column counts only the exceptions) are reported apart, with the planner's own `compute_ms` and the request
size. The recorder is one more subscriber on two cores: it slows the loop a little (the RTF printed is
that of the recorded run; `paas eval` gives the one without it).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

import msgspec

from schemas import keys

STAGES = ("estimate", "predictions", "request", "reply", "command", "next_tick")
_STAGE_KEYS = {
    "estimate": keys.session_ego_estimate,
    "predictions": keys.session_predictions,
    "request": keys.session_planner_request,
    "reply": keys.session_planner_reply,
    "command": keys.session_agent_trajectory,
}


def tick_timeline(recording: str | Path, session: str) -> dict:
    """Per-tick stage times of `session` in `recording` (see the module doc), summarised by tick kind."""
    from services.recorder.core import read_messages

    topics = {fn(session): name for name, fn in _STAGE_KEYS.items()}
    truth = keys.session_ground_truth(session)
    events = []
    for _schema, channel, message in read_messages(recording):
        if channel.topic == truth:
            tick = int(msgspec.msgpack.decode(message.data).get("tick", -1))
            events.append((message.log_time, "truth", tick, message.data))
        elif channel.topic in topics:
            events.append((message.log_time, topics[channel.topic], None, message.data))
    events.sort(key=lambda e: e[0])
    rows: dict[int, dict] = {}
    origin: dict[int, int] = {}
    current = None
    compute, request_bytes = [], []
    for t_ns, kind, tick, data in events:
        if kind == "truth":
            if current is not None and tick == current + 1:
                rows[current]["next_tick"] = (t_ns - origin[current]) / 1e6
            current = tick
            origin[tick] = t_ns
            rows[tick] = {"planned": False}
            continue
        if current is None:
            continue
        row = rows[current]
        row.setdefault(kind, (t_ns - origin[current]) / 1e6)
        if kind == "request":
            row["planned"] = True
            request_bytes.append(len(data))
        elif kind == "reply":
            compute.append(float(msgspec.msgpack.decode(data).get("stats", {}).get("compute_ms", 0.0)))
    ticks = sorted(rows)[1:-1]  # the first tick waits for start-up, the last has no successor
    out: dict = {"ticks": len(ticks)}
    for label, planned in (("planned", True), ("held", False)):
        sel = [rows[k] for k in ticks if rows[k]["planned"] == planned]
        summary = {"ticks": len(sel)}
        for stage in STAGES:
            vals = sorted(r[stage] for r in sel if stage in r)
            if vals:
                summary[stage] = {
                    "p50_ms": round(statistics.median(vals), 3),
                    "p90_ms": round(vals[int(0.9 * (len(vals) - 1))], 3),
                    "n": len(vals),
                }
        out[label] = summary
    if compute:
        out["planner_compute_p50_ms"] = round(statistics.median(compute), 3)
        out["request_kb_p50"] = round(statistics.median(request_bytes) / 1e3, 1)
    return out


def record_run(scenario_name: str, seed: int, out_dir: Path) -> tuple[Path, str, dict]:
    """One recorded run over the bus: (recording, session, its metrics as a dict)."""
    from paas.launcher import running_services
    from services.simulator.evaluation import resolve, run_on_bus

    (path, scenario), *_ = resolve([scenario_name])
    recording = out_dir / f"{scenario.name}-s{seed}.mcap"
    with running_services(planners=1) as stack:
        m = run_on_bus(stack.endpoint, path, scenario, seed, "planner", timeout=900.0, record=(recording, stack.watch))
    return recording, m.session, msgspec.to_builtins(m)


def _session_of(recording: Path) -> str:
    from services.recorder.core import read_messages, session_id_of

    for _schema, channel, _message in read_messages(recording):
        sid = session_id_of(channel.topic)
        if sid:
            return sid
    raise ValueError(f"{recording}: no session messages")


def _cell(row: dict, stage: str) -> str:
    """'p50 / p90', with the count when only some of the ticks had that stage (e.g. a held tick's late set)."""
    if stage not in row:
        return "-"
    v = row[stage]
    part = f" ({v['n']})" if v["n"] < row["ticks"] else ""
    return f"{v['p50_ms']:.2f} / {v['p90_ms']:.2f}{part}"


def print_table(name: str, result: dict, out=sys.stdout) -> None:
    rtf = result.get("rtf")
    head = f"{name}: {result['ticks']} ticks" + (f", {rtf:.2f}x real time (recorded)" if rtf else "")
    if "planner_compute_p50_ms" in result:
        head += f"; planner compute p50 {result['planner_compute_p50_ms']} ms, request {result['request_kb_p50']} kB"
    print(head, file=out)
    print(f"  {'ms after the tick':18s} " + " ".join(f"{s:>19s}" for s in STAGES), file=out)
    for label in ("planned", "held"):
        row = result[label]
        cells = " ".join(f"{_cell(row, s):>19s}" for s in STAGES)
        print(f"  {label + ' (' + str(row['ticks']) + ')':18s} {cells}", file=out)
    print("  (p50 / p90 ms from the receipt of the tick's ground truth; (n): only n ticks had it)", file=out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="paas bench loop", description=__doc__)
    ap.add_argument("scenarios", nargs="*", default=["red_light_queue", "junction_pedestrians"])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--recording", type=Path, help="analyse this recording instead of running")
    ap.add_argument("--keep", type=Path, help="keep the recordings in this folder")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the tables")
    args = ap.parse_args(argv)
    results = {}
    if args.recording is not None:
        results[args.recording.stem] = tick_timeline(args.recording, _session_of(args.recording))
    else:
        with tempfile.TemporaryDirectory(prefix="paas-loop-") as tmp:
            folder = args.keep or Path(tmp)
            folder.mkdir(parents=True, exist_ok=True)
            for name in args.scenarios:
                recording, session, metrics = record_run(name, args.seed, folder)
                result = tick_timeline(recording, session)
                if metrics.get("wall_time"):
                    result["rtf"] = round(metrics["sim_time"] / metrics["wall_time"], 3)
                result["driving_score"] = metrics.get("driving_score")
                results[name] = result
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for name, result in results.items():
            print_table(name, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
