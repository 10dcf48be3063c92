"""Command-line flags every PaaS sub-command shares, in the style of zenoh-python's examples."""

from __future__ import annotations

import argparse

from paas import bus


def add_zenoh_args(parser: argparse.ArgumentParser, *, listen: bool = False) -> None:
    """Add `--connect ENDPOINT` (repeatable) and, for processes that may listen, `--listen ENDPOINT`."""
    group = parser.add_argument_group("zenoh")
    group.add_argument(
        "-e",
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to connect to (repeatable; default ${bus.CONNECT_ENV} or {bus.DEFAULT_CONNECT})",
    )
    if listen:
        group.add_argument(
            "-l",
            "--listen",
            action="append",
            metavar="ENDPOINT",
            help=f"endpoint to listen on (repeatable; default {bus.DEFAULT_LISTEN})",
        )


def add_config_arg(parser: argparse.ArgumentParser, service: str) -> None:
    """Add `--config FILE` (TOML; overridden by PAAS_<SERVICE>_* variables and flags)."""
    parser.add_argument(
        "--config",
        metavar="FILE",
        help=f"TOML settings file (overridden by PAAS_{service.upper()}_<FIELD> variables, then flags)",
    )


def add_service_args(parser: argparse.ArgumentParser, service: str) -> None:
    """The flags every service process has: `--instance`, `--log-level`, `--connect`, `--config`."""
    from paas.log import LEVELS

    parser.add_argument("--instance", help="instance id (default <hostname>-<pid>)")
    parser.add_argument("--log-level", choices=LEVELS)
    add_zenoh_args(parser)
    add_config_arg(parser, service)


def run_service(args: argparse.Namespace, service: str, config_type: type, main, *fields: str, **extra) -> int:
    """Load `config_type` (file, then env, then these flags) and run the service's `main(config)`.

    `fields` name flags whose attribute is the config field of the same name; `extra` maps
    config fields to values computed by the caller. Flags left unset (None) do not override.
    """
    from paas.config import load_config

    overrides = {"connect": args.connect, "instance": args.instance, "log_level": args.log_level}
    overrides.update({name: getattr(args, name) for name in fields})
    overrides.update(extra)
    return main(load_config(config_type, service, file=args.config, overrides=overrides))
