"""``paas map ...`` command-line tools.

The main CLI (``paas/cli.py``) calls :func:`register` with its sub-parsers;
``python -m paas.maps.cli map stats FILE.xodr`` runs the same commands alone.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

from paas.maps.errors import MapError
from paas.maps.model import DRIVABLE_LANE_TYPES
from paas.maps.roadmap import DEFAULT_STEP, RoadMap, load_map


def map_stats(roadmap: RoadMap) -> dict[str, Any]:
    """Summary figures of a loaded map (what ``map stats`` prints)."""
    odr = roadmap.odr
    lanes = list(roadmap.lanes.values())
    return {
        "file": roadmap.name,
        "roads": len(odr.roads),
        "junctions": len(odr.junctions),
        "lane_sections": sum(len(r.sections) for r in odr.roads.values()),
        "lanes_by_type": dict(sorted(Counter(l.type for l in lanes).items())),
        "driving_km": round(roadmap.centreline_km({"driving"}), 3),
        "drivable_km": round(roadmap.centreline_km(DRIVABLE_LANE_TYPES), 3),
        "all_lanes_km": round(roadmap.centreline_km(), 3),
        "junction_connector_km": round(
            sum(l.length for l in lanes if l.in_junction and l.type == "driving") / 1000.0, 3
        ),
        "lane_graph": {
            "nodes": roadmap.graph.number_of_nodes(),
            "edges": roadmap.graph.number_of_edges(),
            "lane_changes": sum(1 for *_, k in roadmap.graph.edges(data="kind") if k == "lane_change"),
        },
        "signals_by_type": dict(sorted(Counter(s.type for s in roadmap.signals).items())),
        "signals_by_kind": dict(sorted(Counter(s.kind for s in roadmap.signals).items())),
        "signal_references": sum(len(r.signal_references) for r in odr.roads.values()),
        "crosswalks": len(roadmap.crosswalks),
        "geo_reference": odr.header.geo_reference,
        "lat_0": odr.header.lat_0,
        "lon_0": odr.header.lon_0,
    }


def _format(stats: dict[str, Any]) -> str:
    lines = [f"map            {stats['file']}  ({stats['load_s']:.2f} s to load)"]
    lines.append(
        f"roads          {stats['roads']}  junctions {stats['junctions']}  lane sections {stats['lane_sections']}"
    )
    lines.append("lanes by type  " + ", ".join(f"{k} {v}" for k, v in stats["lanes_by_type"].items()))
    lines.append(
        f"centreline km  driving {stats['driving_km']:.3f} (junction connectors "
        f"{stats['junction_connector_km']:.3f})  all lanes {stats['all_lanes_km']:.3f}"
    )
    g = stats["lane_graph"]
    lines.append(f"lane graph     {g['nodes']} lanes, {g['edges']} edges ({g['lane_changes']} lane changes)")
    kinds = ", ".join(f"{k} {v}" for k, v in stats["signals_by_kind"].items()) or "none"
    types = ", ".join(f"{k}: {v}" for k, v in stats["signals_by_type"].items()) or "none"
    lines.append(f"signals        {kinds}  (by type {types}; {stats['signal_references']} references)")
    lines.append(f"crosswalks     {stats['crosswalks']}")
    geo = stats["geo_reference"] or "-"
    lines.append(f"geoReference   {geo}  (lat_0 {stats['lat_0']}, lon_0 {stats['lon_0']})")
    return "\n".join(lines)


def _stats(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    try:
        roadmap = load_map(args.file, step=args.step)
    except MapError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stats = map_stats(roadmap)
    stats["load_s"] = round(time.perf_counter() - start, 3)
    print(json.dumps(stats, indent=2) if args.json else _format(stats))
    return 0


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``map`` command (with ``stats``) to a parent CLI's sub-parsers."""
    parser = subparsers.add_parser("map", help="OpenDRIVE map tools", description="OpenDRIVE (.xodr) map tools.")
    commands = parser.add_subparsers(dest="map_command", metavar="COMMAND", required=True)
    stats = commands.add_parser("stats", help="summarise an .xodr map")
    stats.add_argument("file", type=Path, metavar="FILE.xodr")
    stats.add_argument("--json", action="store_true", help="print machine-readable JSON")
    stats.add_argument("--step", type=float, default=DEFAULT_STEP, help="lane sampling step in metres")
    stats.set_defaults(func=_stats)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m paas.maps.cli map stats FILE``."""
    parser = argparse.ArgumentParser(prog="paas")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
