"""`paas bench TARGET [ARGS...]`: run a service's benchmark; arguments go to it untouched."""

from __future__ import annotations

import argparse
import importlib

BENCHES = {
    "planner": "services.planner.bench:main",
    "prediction": "services.prediction.quality:main",
    "sim": "services.simulator.world.bench:main",
    "localization": "services.localization.bench:main",
    "recorder": "services.recorder.load_bench:main",
    "faults": "paas.runner.faults:main",
    "lidar": "services.simulator.sensors.lidar_bench:main",
    "perception": "services.perception.bench:main",
    "camera": "services.simulator.sensors.camera:bench",
    "lights": "services.perception.lights.bench:main",
    "perception-service": "services.perception.service_bench:main",
    "loop": "services.simulator.loop_bench:main",
}
"""Benchmark entry points, `module:function(argv) -> int | None`, imported only when run."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `bench` sub-command."""
    p = subparsers.add_parser("bench", help="run a benchmark (e.g. paas bench planner --json)", description=__doc__)
    p.add_argument("target", choices=sorted(BENCHES), help="what to benchmark")
    p.add_argument("args", nargs=argparse.REMAINDER, help="arguments of the benchmark (see paas bench TARGET -h)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    module, _, function = BENCHES[args.target].partition(":")
    result = getattr(importlib.import_module(module), function)(list(args.args))
    return int(result or 0)
