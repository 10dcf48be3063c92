"""`paas`: one command line for every PaaS service and tool.

Each sub-command lives in a module exposing `register(subparsers)`, which adds
its parser(s) and sets `func(args) -> int | None` via `set_defaults`. A new
service adds its commands to COMMANDS. Only the module of the command being run
is imported (so `paas health` in a healthcheck stays fast); `paas --help` imports
them all. A module listed in OPTIONAL may be absent.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

import zenoh

from paas import placement
from paas.config import ConfigError

COMMANDS = {
    "router": "paas.router",
    "planner": "services.planner.cli",
    "plan": "services.planner.cli",
    "health": "paas.health",
    "bench": "paas.bench",
    "demo": "paas.demo",
    "up": "paas.runner.cli",
    "map": "paas.maps.cli",
    "pipeline": "services.planner.pipeline.cli",
    "simulator": "services.simulator.cli",
    "sim": "services.simulator.cli",
    "eval": "services.simulator.cli",
    "record": "services.recorder.cli",
    "export": "services.recorder.export",
    "render": "services.recorder.render",
    "replay": "services.recorder.replay",
    "foxglove": "services.recorder.bridge",
    "prediction": "services.prediction.cli",
    "perception": "services.perception.cli",
    "localization": "services.localization.cli",
}
OPTIONAL = {"paas.maps.cli"}


def _register(module_name: str, subparsers: argparse._SubParsersAction) -> None:
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if module_name in OPTIONAL and exc.name is not None and module_name.startswith(exc.name):
            return  # the optional module is not there (a missing dependency of it still fails loudly)
        raise
    module.register(subparsers)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with every sub-command, or only the modules serving `command` when it is known."""
    parser = argparse.ArgumentParser(prog="paas", description="PaaS - Planning as a Service")
    parser.add_argument(
        "--cpus",
        metavar="LIST",
        help=f"run this process on these CPUs only, e.g. 0 or 0-1 (default ${placement.CPUS_ENV}; empty: any)",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    modules = [COMMANDS[command]] if command in COMMANDS else list(dict.fromkeys(COMMANDS.values()))
    for name in modules:
        _register(name, subparsers)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The sub-command's name in `argv`, past the global `--cpus LIST` (None when there is none)."""
    rest = argv[2:] if argv[:1] == ["--cpus"] else argv[1:] if argv[:1] and argv[0].startswith("--cpus=") else argv
    return rest[0] if rest else None


def main(argv: Sequence[str] | None = None) -> int:
    """Parse `argv` and run the chosen sub-command; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(_command_of(argv)).parse_args(argv)
    try:
        if args.cpus is not None:
            placement.pin_from(args.cpus, where="--cpus")
        else:
            placement.pin_from(os.environ.get(placement.CPUS_ENV))
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"paas {args.command}: configuration error: {exc}", file=sys.stderr)
        return 2
    except zenoh.ZError as exc:
        print(f"paas {args.command}: zenoh: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
