"""`paas perception --session ID`: a session's objects from its LiDAR sweeps, its traffic lights from its camera."""

from __future__ import annotations

import argparse

from paas import cli_args
from services.perception.config import POSE_SOURCES, SERVICE, PerceptionConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `perception` sub-command."""
    p = subparsers.add_parser(
        "perception", help="detect and track objects from LiDAR sweeps, read traffic lights from the camera"
    )
    p.add_argument("--session", help="session id")
    p.add_argument(
        "--pose-source",
        choices=POSE_SOURCES,
        help="ego pose for the map frame (auto: the localization estimate once it runs, ground truth before)",
    )
    p.add_argument(
        "--lidar", action=argparse.BooleanOptionalAction, default=None, help="process LiDAR sweeps (default on)"
    )
    p.add_argument(
        "--camera", action=argparse.BooleanOptionalAction, default=None, help="process camera images (default on)"
    )
    cli_args.add_service_args(p, SERVICE)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from services.perception.service import main

    return cli_args.run_service(args, SERVICE, PerceptionConfig, main, "session", "pose_source", "lidar", "camera")
