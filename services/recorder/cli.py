"""`paas record OUT.mcap [--keys EXPR] [--connect EP]`: record bus messages into an MCAP file."""

from __future__ import annotations

import argparse

from paas import cli_args
from services.recorder.config import DEFAULT_KEYS, SERVICE, RecorderConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `record`."""
    p = subparsers.add_parser("record", help="record bus messages into an MCAP file")
    p.add_argument("output", metavar="OUT.mcap", help="MCAP file to write")
    p.add_argument("--keys", help=f"key expression to record (default {DEFAULT_KEYS})")
    p.add_argument("--flush-period", type=float, dest="flush_period_s", help="write the open chunk this often, s")
    p.add_argument("--chunk-size", type=int, help="chunk size, bytes")
    p.add_argument("--compression", choices=("zstd", "lz4", "none"))
    p.add_argument(
        "--no-map", dest="fetch_maps", action="store_const", const=False, help="do not query and record session maps"
    )
    cli_args.add_service_args(p, SERVICE)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from services.recorder.service import main

    return cli_args.run_service(
        args,
        SERVICE,
        RecorderConfig,
        main,
        "output",
        "keys",
        "flush_period_s",
        "chunk_size",
        "compression",
        "fetch_maps",
    )
