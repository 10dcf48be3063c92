"""`paas prediction --session ID`: publish map-based predictions of a session's objects every frame."""

from __future__ import annotations

import argparse

from paas import cli_args
from services.prediction.config import SERVICE, PredictionConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `prediction` sub-command."""
    p = subparsers.add_parser("prediction", help="predict a session's objects (dense lane graph + pure pursuit)")
    p.add_argument("--session", help="session id")
    cli_args.add_service_args(p, SERVICE)
    p.add_argument(
        "--objects-source",
        choices=("auto", "perception", "ground_truth"),
        dest="objects_source",
        help="predict the perception service's tracks or the ground truth's actors (default auto: tracks when it runs)",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from services.prediction.service import main

    return cli_args.run_service(args, SERVICE, PredictionConfig, main, "session", "objects_source")
