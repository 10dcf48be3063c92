"""`paas sim` / `paas eval`: run scenarios closed loop and print the CARLA Leaderboard table.

Over the bus (default): one router and one planner for the whole evaluation; per run a simulator
and a pipeline process on a fresh session id, lockstep; the simulator writes its final Metrics to a
file this runner reads. `--in-process` runs the same cores (world, scorer, pipeline, planner) in this
process without the bus: faster, for development. Agents: the lattice planner, and the baseline lane
follower with IDM (no planner) so the table compares.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import uuid
from pathlib import Path

import msgspec

from schemas.session import Metrics
from services.simulator.scoring.report import format_table, results_json
from services.simulator.world.scenario import SCENARIO_DIR, Scenario, load_scenario


def resolve(names: list[str]) -> list[tuple[Path, Scenario]]:
    """Scenario names (scenarios/<name>.yaml) or paths; every scenario of the suite when empty."""
    paths = [Path(n) if n.endswith((".yaml", ".yml")) else Path(SCENARIO_DIR) / f"{n}.yaml" for n in names]
    if not paths:
        paths = sorted(Path(SCENARIO_DIR).glob("*.yaml"))
    return [(p, load_scenario(p)) for p in paths]


def run_in_process(
    scenario: Scenario,
    seed: int,
    agent: str,
    *,
    prediction: bool = False,
    localization: bool = True,
    perception: bool = False,
) -> Metrics:
    """One run with the cores in this process (no bus); `prediction` adds the map-based predictor;
    `localization` (default) drives on the localization filter's estimate of the simulated GNSS/IMU/
    speedometer instead of the true ego state; `perception` replaces the frame's actors and traffic lights
    by what the perception cores make of the simulated LiDAR and camera (prediction then runs on tracks)."""
    from services.planner.core.planner import Planner
    from services.planner.pipeline.agent import PipelineAgent
    from services.planner.pipeline.baseline import baseline_plan
    from services.planner.pipeline.core import CoreConfig, PipelineCore
    from services.simulator.run import InProcessLocalization, InProcessPerception, SimRun
    from services.simulator.run import run_in_process as loop

    run = SimRun(scenario, seed, session=f"local-{seed}")
    core = PipelineCore(run.world.roadmap, run.route, CoreConfig(speed_cap=scenario.speed_cap))
    plan = baseline_plan if agent == "baseline" else Planner().plan
    predict = None
    if prediction:
        from services.prediction import Predictor

        predictor = Predictor(run.world.roadmap)
        predict = lambda gt: (predictor.predict(gt), gt.stamp)  # noqa: E731
    localize = InProcessLocalization(run) if localization else None
    perceive = InProcessPerception(run) if perception else None
    return loop(run, PipelineAgent(core, plan, predict=predict, localize=localize, perceive=perceive))


def run_on_bus(
    endpoint: str,
    path: Path,
    scenario: Scenario,
    seed: int,
    agent: str,
    timeout: float,
    *,
    record=None,
    localization: bool = True,
    prediction: bool = True,
    perception: bool = False,
) -> Metrics:
    """One run as real processes on the router at `endpoint`: a simulator and a pipeline on a new session,
    plus (`localization`, default) the localization service, whose estimate the pipeline drives on, and
    (`prediction`, default) the prediction service, whose hypotheses the pipeline uses while fresh, and
    (`perception`) the simulator's LiDAR and camera with the perception service, whose tracks and light
    states replace the ground truth's actors and lights for the pipeline and the prediction service.

    `record` = (mcap path, LivelinessWatch of the router): a recorder captures the whole session first.
    """
    from paas.launcher import ServiceProcess, paas_command
    from schemas import keys

    sid = f"{scenario.name.replace('_', '-')}-s{seed}-{uuid.uuid4().hex[:6]}"
    with tempfile.TemporaryDirectory(prefix="paas-eval-") as tmp:
        results = Path(tmp) / "metrics.json"
        recorder = None
        if record is not None:
            out, watch = record
            instance = f"rec-{sid}"
            recorder = ServiceProcess(
                instance,
                paas_command(
                    "record",
                    str(out),
                    "--keys",
                    keys.session_all(sid),
                    "--connect",
                    endpoint,
                    "--instance",
                    instance,
                    "--log-level",
                    "warning",
                ),
            )
            watch.wait_for(keys.alive("recorder", instance), timeout=30.0, proc=recorder)
        sim = ServiceProcess(
            f"simulator-{sid}",
            paas_command(
                "simulator",
                "--scenario",
                str(path),
                "--session",
                sid,
                "--seed",
                str(seed),
                "--connect",
                endpoint,
                "--results",
                str(results),
                *(("--lidar", "--camera") if perception else ()),
                "--log-level",
                "warning",
            ),
        )
        seeing = ("--objects-source", "perception" if perception else "ground_truth")
        per = None
        if perception:
            per = ServiceProcess(
                f"perception-{sid}",
                paas_command(
                    "perception",
                    "--session",
                    sid,
                    "--connect",
                    endpoint,
                    "--pose-source",
                    "localization" if localization else "ground_truth",
                    "--log-level",
                    "warning",
                ),
            )
        loc = None
        if localization:
            loc = ServiceProcess(
                f"localization-{sid}",
                paas_command("localization", "--session", sid, "--connect", endpoint, "--log-level", "warning"),
            )
        pred = None
        if prediction:
            pred = ServiceProcess(
                f"prediction-{sid}",
                paas_command("prediction", "--session", sid, "--connect", endpoint, *seeing, "--log-level", "warning"),
            )
        pipe = ServiceProcess(
            f"pipeline-{sid}",
            paas_command(
                "pipeline",
                "--session",
                sid,
                "--connect",
                endpoint,
                "--agent",
                agent,
                "--speed-cap",
                str(scenario.speed_cap),
                "--ego-source",
                "estimate" if localization else "ground_truth",
                *seeing,
                "--log-level",
                "warning",
            ),
        )
        try:
            sim.proc.wait(timeout=timeout)
        finally:
            pipe.stop()
            sim.stop()
            if loc is not None:
                loc.stop()
            if pred is not None:
                pred.stop()
            if per is not None:
                per.stop()
            if recorder is not None:
                recorder.stop()  # SIGTERM: the recorder writes the MCAP summary
                recorder.cleanup()
        if not results.exists():
            raise RuntimeError(f"{sid}: the simulator wrote no results:\n{sim.log()[-4000:]}\n{pipe.log()[-4000:]}")
        metrics = msgspec.convert(json.loads(results.read_text()), Metrics)
        sim.cleanup()
        pipe.cleanup()
        if loc is not None:
            loc.cleanup()
        if pred is not None:
            pred.cleanup()
        if per is not None:
            per.cleanup()
        return metrics


def evaluate(
    runs,
    agents,
    *,
    in_process: bool,
    prediction: bool = False,
    localization: bool = True,
    perception: bool = False,
    progress=sys.stderr,
) -> dict[str, list[Metrics]]:
    """Every (scenario, seed) for every agent; metrics per agent, in run order."""
    from contextlib import nullcontext

    from paas.launcher import running_services

    results: dict[str, list[Metrics]] = {a: [] for a in agents}
    total = sum(len(seeds) for _, _, seeds in runs) * len(agents)
    done, t0 = 0, time.perf_counter()
    with nullcontext() if in_process else running_services(planners=1) as stack:
        for agent in agents:
            for path, scenario, seeds in runs:
                for seed in seeds:
                    t = time.perf_counter()
                    if in_process:
                        m = run_in_process(
                            scenario,
                            seed,
                            agent,
                            prediction=prediction,
                            localization=localization,
                            perception=perception,
                        )
                    else:
                        m = run_on_bus(
                            stack.endpoint,
                            path,
                            scenario,
                            seed,
                            agent,
                            timeout=scenario.timeout * 10 + 60,
                            localization=localization,
                            prediction=prediction,
                            perception=perception,
                        )
                    results[agent].append(m)
                    done += 1
                    bar = "#" * round(30 * done / total)
                    rtf = m.sim_time / m.wall_time if m.wall_time > 0 else float("nan")
                    print(
                        f"\r[{bar:<30}] {done}/{total} {agent:<8} {scenario.name} seed {seed}: DS {m.driving_score:5.1f}"
                        f" ({m.end}, {time.perf_counter() - t:4.1f} s, RTF {rtf:.1f}x)   ",
                        file=progress,
                        end="\n" if done == total else "",
                        flush=True,
                    )
    print(f"{total} runs in {time.perf_counter() - t0:.0f} s", file=progress)
    return results


def rtf_table(metrics: list[Metrics]) -> str:
    """Real-time factor per scenario (sim time / wall time, mean over seeds), then the whole suite's
    (all sim time / all wall time of the runs' ticking)."""
    per: dict[str, list[float]] = {}
    timed = [m for m in metrics if m.wall_time > 0]
    for m in timed:
        per.setdefault(m.scenario, []).append(m.sim_time / m.wall_time)
    text = "  ".join(f"{k} {sum(v) / len(v):.1f}x" for k, v in sorted(per.items()))
    if len(per) > 1:
        suite = sum(m.sim_time for m in timed) / sum(m.wall_time for m in timed)
        text += f"  | suite {suite:.2f}x"
    return text


def main(args: argparse.Namespace) -> int:
    runs = [(p, sc, args.seeds or list(sc.seeds)) for p, sc in resolve(list(args.scenarios))]
    agents = ["planner", "baseline"] if args.agent == "both" else [args.agent]
    localization = getattr(args, "localization", True)
    perception = getattr(args, "perception", True)
    results = evaluate(
        runs,
        agents,
        in_process=args.in_process,
        prediction=args.prediction,
        localization=localization,
        perception=perception,
    )
    for agent, metrics in results.items():
        where = "in process" if args.in_process else "over Zenoh, lockstep"
        pred = ", map-based prediction" if args.prediction else ", constant-velocity obstacles"
        pred += ", estimated ego state" if localization else ", true ego state"
        pred += ", perceived objects and lights" if perception else ", true objects and lights"
        print(f"\n== agent: {agent} ({where}{pred}) ==")
        print(format_table(metrics))
        print(f"real-time factor per scenario: {rtf_table(metrics)}")
    if args.json_out:
        out = {
            agent: results_json(metrics, route_ids=[f"{m.scenario}-seed{m.seed}" for m in metrics])
            for agent, metrics in results.items()
        }
        Path(args.json_out).write_text(json.dumps(out, indent=2))
        print(f"results JSON: {args.json_out}")
    return 0
