"""`paas perception --session ID`: detect and track a session's objects from its LiDAR sweeps."""

from __future__ import annotations

import argparse

from paas import cli_args
from services.perception.config import SERVICE, PerceptionConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `perception` sub-command."""
    p = subparsers.add_parser("perception", help="detect and track objects from LiDAR sweeps (classical + Kalman)")
    p.add_argument("--session", help="session id")
    p.add_argument("--pose-source", choices=["ground_truth", "localization"], help="ego pose for the map frame")
    cli_args.add_service_args(p, SERVICE)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from services.perception.service import main

    return cli_args.run_service(args, SERVICE, PerceptionConfig, main, "session", "pose_source")
