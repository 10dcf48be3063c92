"""`paas router`: a Zenoh router in Python, the hub every PaaS service connects to as a client.

It is a plain Zenoh router (`zenoh.open` in router mode, multicast scouting off)
plus one liveliness token `keys.alive("router", instance)`, so `paas health router`
can check it end to end. In deployments it is swappable for the official zenohd
image (`eclipse/zenoh`, listening on tcp/[::]:7447): services only need an endpoint;
only the `paas health router` check relies on this router's token.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from dataclasses import field

from paas import bus, cli_args
from paas.config import about, each, instance_of, load_config
from paas.log import LEVELS, LogLevel, setup_logging

log = logging.getLogger("paas.router")

SERVICE = "router"


@dataclasses.dataclass(frozen=True)
class RouterConfig:
    """Settings of `paas router` (env prefix PAAS_ROUTER_)."""

    listen: list[str] = field(
        default_factory=lambda: [bus.DEFAULT_LISTEN], metadata=about("endpoints to listen on", each(bus.check_endpoint))
    )
    connect: list[str] = field(default_factory=list, metadata=about("other routers to join", each(bus.check_endpoint)))
    instance: str = field(default_factory=bus.default_instance, metadata=about("instance id", instance_of(SERVICE)))
    log_level: LogLevel = field(default="info", metadata=about("log level"))


def run(config: RouterConfig) -> int:
    """Run the router until SIGTERM / SIGINT; returns the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    with bus.ServiceRuntime(
        SERVICE, config.instance, mode="router", listen=config.listen, connect=config.connect or None
    ) as rt:
        rt.declare_alive()
        log.info("listening on %s (zid %s)", ", ".join(config.listen), rt.session.zid())
        reason = rt.wait()
        log.info("stopping (%s)", reason)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `router` sub-command."""
    p = subparsers.add_parser("router", help="run a Zenoh router (the bus hub)", description=__doc__)
    cli_args.add_zenoh_args(p, listen=True)
    cli_args.add_config_arg(p, SERVICE)
    p.add_argument("--instance", help="instance id (default <hostname>-<pid>)")
    p.add_argument("--log-level", choices=LEVELS)
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    overrides = {"listen": args.listen, "connect": args.connect, "instance": args.instance}
    overrides["log_level"] = args.log_level
    return run(load_config(RouterConfig, SERVICE, file=args.config, overrides=overrides))
