"""`paas prediction --session ID`: publish map-based predictions of a session's objects every frame."""

from __future__ import annotations

import argparse

from paas import cli_args
from paas.config import load_config
from paas.log import LEVELS
from services.prediction.config import SERVICE, PredictionConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `prediction` sub-command."""
    p = subparsers.add_parser("prediction", help="predict a session's objects (dense lane graph + pure pursuit)")
    p.add_argument("--session", help="session id")
    p.add_argument("--instance")
    p.add_argument("--log-level", choices=LEVELS)
    cli_args.add_zenoh_args(p)
    cli_args.add_config_arg(p, SERVICE)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from services.prediction.service import main

    overrides = {
        "session": args.session,
        "connect": args.connect,
        "instance": args.instance,
        "log_level": args.log_level,
    }
    return main(load_config(PredictionConfig, SERVICE, file=args.config, overrides=overrides))
