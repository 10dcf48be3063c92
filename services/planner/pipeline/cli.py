"""`paas pipeline --session ID`: turn a simulation session's world into plan requests and agent commands."""

from __future__ import annotations

import argparse

from paas import cli_args
from services.planner.pipeline.config import SERVICE, PipelineConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `pipeline` sub-command (wired into paas/cli.py's COMMANDS by its owner)."""
    p = subparsers.add_parser(
        "pipeline",
        help="plan for one simulation session (ground truth -> planner -> agent commands)",
        description="Subscribe to a session's clock, ground truth and route, fetch its map, query the planner "
        "every frame and publish the agent's trajectory (a braking fallback when planning fails).",
    )
    p.add_argument("--session", help="session id (required here or in the config / PAAS_PIPELINE_SESSION)")
    cli_args.add_service_args(p, SERVICE)
    p.add_argument("--planner-timeout", type=float, dest="planner_timeout_s", help="seconds to wait for a plan")
    p.add_argument("--speed-cap", type=float, dest="speed_cap", help="scenario speed cap, m/s")
    p.add_argument("--agent", choices=("planner", "baseline"), help="planner (default) or the IDM baseline")
    p.add_argument(
        "--ego-source",
        choices=("auto", "estimate", "ground_truth"),
        dest="ego_source",
        help="ego state from the localization estimate or ground truth (default auto: the estimate when it runs)",
    )
    p.add_argument(
        "--objects-source",
        choices=("auto", "perception", "ground_truth"),
        dest="objects_source",
        help="actors and light states from the perception service or ground truth (default auto: perception when it runs)",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from services.planner.pipeline.service import main

    return cli_args.run_service(
        args,
        SERVICE,
        PipelineConfig,
        main,
        "session",
        "planner_timeout_s",
        "speed_cap",
        "agent",
        "ego_source",
        "objects_source",
    )
