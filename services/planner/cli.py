"""Planner sub-commands: `paas planner` (run the service) and `paas plan REQUEST.json|-` (one query)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import msgspec

from paas import cli_args
from services.planner.config import SERVICE, PlannerServiceConfig

EXIT_ERROR_STATUS = 1
EXIT_NO_REPLY = 3


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `planner` and `plan` sub-commands."""
    p = subparsers.add_parser("planner", help="run a planner replica", description="Run one planner replica.")
    cli_args.add_service_args(p, SERVICE)
    p.set_defaults(func=_run_service)

    q = subparsers.add_parser(
        "plan",
        help="send one PlanRequest (JSON) and print the PlanReply (JSON)",
        description="Send one PlanRequest read as JSON from a file or stdin ('-'); print the reply as JSON. "
        f"Exit 0 for status ok/fallback, {EXIT_ERROR_STATUS} for status error, {EXIT_NO_REPLY} for no reply.",
    )
    q.add_argument("request", metavar="REQUEST.json|-", help="request file, or - for stdin")
    q.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the reply (default 2)")
    cli_args.add_zenoh_args(q)
    q.set_defaults(func=_run_plan)


def _run_service(args: argparse.Namespace) -> int:
    from services.planner.service import main

    return cli_args.run_service(args, SERVICE, PlannerServiceConfig, main)


def _run_plan(args: argparse.Namespace) -> int:
    from services.planner.client import PlannerClient, PlannerError

    try:
        text = sys.stdin.read() if args.request == "-" else Path(args.request).read_text(encoding="utf-8")
        request = json.loads(text)
    except (OSError, ValueError) as exc:
        print(f"paas plan: cannot read {args.request}: {exc}", file=sys.stderr)
        return 2
    if not isinstance(request, dict):
        print("paas plan: the request must be a JSON object", file=sys.stderr)
        return 2
    try:
        with PlannerClient(connect=args.connect, timeout=args.timeout) as client:
            reply = client.plan(request)
    except PlannerError as exc:
        print(f"paas plan: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_NO_REPLY
    print(json.dumps(msgspec.to_builtins(reply), indent=2))
    return EXIT_ERROR_STATUS if reply.status == "error" else 0
