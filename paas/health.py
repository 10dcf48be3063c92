"""`paas health SERVICE`: exit 0 iff a liveliness token of SERVICE is on the bus (compose healthchecks)."""

from __future__ import annotations

import argparse
import sys

import zenoh

from paas import bus, cli_args


def check(
    service: str,
    *,
    connect: list[str] | None = None,
    timeout: float = 2.0,
    instance: str | None = None,
    prefix: str | None = None,
) -> tuple[bool, list[str]]:
    """(healthy, matching instance ids): tokens of `service`, optionally one instance or an id prefix."""
    with bus.open_session(connect) as session:
        found = bus.alive_instances(session, service, timeout=timeout)
    if instance is not None:
        found = [i for i in found if i == instance]
    if prefix is not None:
        found = [i for i in found if i.startswith(prefix)]
    return bool(found), found


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `health` sub-command."""
    p = subparsers.add_parser("health", help="exit 0 iff SERVICE has a liveliness token", description=__doc__)
    p.add_argument("service", metavar="SERVICE", help="service name, e.g. planner or router")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for tokens (default 2)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--instance", help="require this exact instance id")
    which.add_argument(
        "--local",
        action="store_true",
        help="require an instance of this host (id starts with <hostname>-), e.g. this container",
    )
    cli_args.add_zenoh_args(p)
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    prefix = bus.default_instance_prefix() if args.local else None
    try:
        healthy, found = check(
            args.service, connect=args.connect, timeout=args.timeout, instance=args.instance, prefix=prefix
        )
    except (zenoh.ZError, ValueError) as exc:
        print(f"paas health: {exc}", file=sys.stderr)
        return 1
    if healthy:
        print(f"{args.service}: alive ({', '.join(found)})")
        return 0
    print(f"{args.service}: no liveliness token", file=sys.stderr)
    return 1
