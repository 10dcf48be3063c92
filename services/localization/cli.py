"""`paas localization --session ID`: the EKF on a session's GNSS, IMU and speedometer; EgoEstimate out."""

from __future__ import annotations

import argparse

from paas import cli_args
from services.localization.config import SERVICE, LocalizationConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `localization` sub-command."""
    p = subparsers.add_parser("localization", help="estimate the ego state from GNSS, IMU and speedometer (EKF)")
    p.add_argument("--session", help="session id")
    cli_args.add_service_args(p, SERVICE)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from services.localization.service import main

    return cli_args.run_service(args, SERVICE, LocalizationConfig, main, "session")
