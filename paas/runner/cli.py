"""`paas up`: start the services of compose.yaml as local processes, run one scenario, print its results.

    paas up                                   # every service, the default scenario, until it ends
    paas up --scenario cut_in --scale planner=3
    paas up --services router planner --until none    # just a planner to query (Ctrl-C stops)

Endpoints such as `tcp/router:7447` become a free loopback port, volume paths become host folders
(`./out` by default: the recording `<session>.mcap` and the scores `<session>.results.json`).
"""

from __future__ import annotations

import argparse
import os
import sys
import uuid
from pathlib import Path

from paas.runner import compose

DEFAULT_COMPOSE = "compose.yaml"


def _scale(text: str) -> tuple[str, int]:
    name, _, n = text.partition("=")
    if not name or not n.isdigit():
        raise argparse.ArgumentTypeError(f"expected SERVICE=N, got {text!r}")
    return name, int(n)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `up` sub-command."""
    p = subparsers.add_parser(
        "up",
        help="run compose.yaml's services as local processes (one scenario, results printed)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--compose", "-f", default=None, help=f"compose file (default ./{DEFAULT_COMPOSE})")
    p.add_argument("--scenario", help="scenario name (scenarios/<name>.yaml); sets PAAS_SCENARIO")
    p.add_argument("--session", help="session id (default: a fresh up-<hex>); sets PAAS_SESSION")
    p.add_argument("--out", help="host folder for recordings and results; sets PAAS_OUT")
    p.add_argument("--services", nargs="+", metavar="SERVICE", help="only these (and what they depend on)")
    p.add_argument("--scale", type=_scale, action="append", default=[], metavar="SERVICE=N", help="replicas")
    p.add_argument(
        "--until",
        default="simulator",
        help="stop everything when this service has exited (default simulator; 'none': run until Ctrl-C)",
    )
    p.add_argument(
        "--quiet", nargs="+", default=[], metavar="SERVICE", help="show only these services' warnings and errors"
    )
    p.add_argument("--health-timeout", type=float, default=90.0, help="seconds a service may take to be healthy")
    p.set_defaults(func=_main)


def environment(args: argparse.Namespace, root: Path, base: dict[str, str] | None = None) -> dict[str, str]:
    """The variables compose.yaml is interpolated with: the caller's, plus what the flags set."""
    env = dict(os.environ if base is None else base)
    if args.scenario:
        env["PAAS_SCENARIO"] = args.scenario
    if args.session:
        env["PAAS_SESSION"] = args.session
    env.setdefault("PAAS_SESSION", f"up-{uuid.uuid4().hex[:6]}")
    if args.out:
        env["PAAS_OUT"] = str(Path(args.out).resolve())
    if "PAAS_SPEED_CAP" not in env:
        cap = _speed_cap(root, env.get("PAAS_SCENARIO"))
        if cap is not None:
            env["PAAS_SPEED_CAP"] = f"{cap:g}"
    return env


def _speed_cap(root: Path, scenario: str | None) -> float | None:
    """The scenario file's speed cap (the pipeline's desired-speed cap), as `paas sim` passes it."""
    if not scenario:
        return None
    from services.simulator.world.scenario import ScenarioError, load_scenario

    path = root / "scenarios" / f"{scenario}.yaml"
    try:
        return load_scenario(path).speed_cap
    except (ScenarioError, OSError) as exc:
        raise compose.ComposeError(f"scenario {scenario!r}: {exc}") from None


def build(args: argparse.Namespace, env: dict[str, str] | None = None):
    """(plan, compose dir, env) for the parsed flags."""
    from paas.launcher import free_port

    path = Path(args.compose or DEFAULT_COMPOSE).resolve()
    root = path.parent
    env = environment(args, root, env)
    services = compose.load(path, env)
    plan = compose.plan(services, wanted=args.services, scale=dict(args.scale), free_port=free_port)
    return plan, root, env


def _main(args: argparse.Namespace) -> int:
    from paas.runner.supervisor import Supervisor

    try:
        plan, root, env = build(args)
    except compose.ComposeError as exc:
        print(f"paas up: {exc}", file=sys.stderr)
        return 2
    for folder in plan.folders:
        folder.mkdir(parents=True, exist_ok=True)
    until = None if args.until == "none" else args.until
    if until is not None and until not in plan.services():
        until = None
    sim = plan.of(until)[0] if until else None
    session = sim.option("--session") if sim is not None else env.get("PAAS_SESSION")
    print(
        f"paas up: {', '.join(r.id for r in plan.replicas)} from {args.compose or DEFAULT_COMPOSE}; "
        f"bus {plan.endpoint or 'external'}; session {session}"
        + (f", scenario {env.get('PAAS_SCENARIO', '(compose default)')}" if sim is not None else ""),
        flush=True,
    )
    sup = Supervisor(plan, cwd=root, until=until, health_timeout=args.health_timeout, quiet=set(args.quiet))
    code = sup.run()
    print(summary(sup, plan, until, session), flush=True)
    print("paas up: all services stopped.", flush=True)
    return code


def summary(sup, plan: compose.Plan, until: str | None, session: str | None) -> str:
    """Results (the until service's --results file), recordings (each `paas record` output), restarts."""
    from paas.runner import report

    out = ["", "== results =="]
    for r in plan.of(until) if until else []:
        results = r.option("--results")
        if results and Path(results).exists():
            out.append(report.format_metrics(report.read_metrics(results)))
            out.append(f"results: {results}")
        elif results:
            out.append(f"{r.id} wrote no results ({results})")
    for r in plan.replicas:
        if r.argv[1] == "record" and len(r.argv) > 2 and Path(r.argv[2]).exists():
            out.append(report.format_recording(report.read_recording(r.argv[2], session)))
    out.append(report.format_restarts(sup.restarts()))
    if sup.error:
        out.append(f"error: {sup.error.splitlines()[0]}")
    return "\n".join(out)
