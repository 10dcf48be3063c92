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
