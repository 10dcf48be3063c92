"""Simulator sub-commands: `paas simulator` (the service), `paas sim SCENARIO` (one run), `paas eval` (the suite)."""

from __future__ import annotations

import argparse

from paas import cli_args
from services.simulator.config import SERVICE, SimulatorConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `simulator`, `sim` and `eval`."""
    p = subparsers.add_parser("simulator", help="serve one scenario run on a session (the service)")
    p.add_argument("--scenario", help="scenario file (YAML)")
    p.add_argument("--session", help="session id")
    p.add_argument("--seed", type=int)
    p.add_argument("--realtime", action="store_true", help="real-time mode instead of lockstep")
    p.add_argument("--agent-deadline", type=float, dest="agent_deadline_s", help="lockstep deadline, s (0: none)")
    p.add_argument("--results", help="write the final metrics as JSON here")
    p.add_argument("--lidar", action="store_true", default=None, help="publish LiDAR sweeps (10 Hz)")
    p.add_argument("--camera", action="store_true", default=None, help="publish front-camera images (10 Hz)")
    cli_args.add_service_args(p, SERVICE)
    p.set_defaults(func=_run_service)

    for name, helptext in (
        ("sim", "run one scenario closed loop and print its scores"),
        ("eval", "run the scenario suite (every seed) and print the Leaderboard table"),
    ):
        q = subparsers.add_parser(name, help=helptext)
        q.add_argument("scenarios", nargs="*" if name == "eval" else 1, help="scenario names or files")
        q.add_argument("--seeds", type=int, nargs="+", help="seeds (default: each scenario's own)")
        q.add_argument(
            "--agent", choices=("planner", "baseline", "both"), default="planner" if name == "sim" else "both"
        )
        q.add_argument("--in-process", action="store_true", help="run without the bus (same cores, no processes)")
        q.add_argument(
            "--constant-velocity",
            dest="prediction",
            action="store_false",
            help="predict obstacles at constant velocity (default: the map-based prediction, in process or as a service)",
        )
        q.add_argument(
            "--ground-truth-ego",
            dest="localization",
            action="store_false",
            help="drive on the true ego state (default: on the localization filter's estimate)",
        )
        q.add_argument(
            "--ground-truth-objects",
            dest="perception",
            action="store_false",
            help="give the agent the true actors and light states (default: perception of the simulated LiDAR and camera)",
        )
        q.add_argument("--json", dest="json_out", help="write the Leaderboard results JSON here")
        q.set_defaults(func=_run_eval)


def _run_service(args: argparse.Namespace) -> int:
    from services.simulator.service import main

    return cli_args.run_service(
        args,
        SERVICE,
        SimulatorConfig,
        main,
        "scenario",
        "session",
        "seed",
        "agent_deadline_s",
        "results",
        "lidar",
        "camera",
        lockstep=False if args.realtime else None,
    )


def _run_eval(args: argparse.Namespace) -> int:
    from services.simulator.evaluation import main

    return main(args)
