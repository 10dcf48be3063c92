"""`paas export foxglove IN.mcap OUT.mcap`: a recording in Foxglove's own schemas, viewable in Foxglove.

Foxglove cannot decode the recorder's msgpack channels, so the export replays the recording through
`SessionScene` (services/recorder/scene.py) and `FoxgloveScene` (services/recorder/foxglove_scene.py,
the same conversion the live bridge uses) into an MCAP file written by foxglove-sdk: SceneUpdate
channels for the map, actors, traffic lights, predictions, reference path, candidates and chosen
trajectory, FrameTransforms on /tf, PointCloud where the session has points. Log times are the
recording's log times, so Foxglove plays the drive at its recorded pace.

Candidates: the pipeline does not ask the planner for them; `--candidates replan` (default)
recomputes them per recorded request with the local planner core (deterministic), `recorded` shows
only those the replies carry.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import foxglove
from foxglove.mcap import MCAPWriteOptions

from services.recorder.core import read_messages
from services.recorder.foxglove_scene import FoxgloveScene
from services.recorder.scene import SessionScene, local_candidates, recording_map


def export_foxglove(
    src: str | Path,
    dst: str | Path,
    *,
    candidates: str = "replan",
    rejected: bool = False,
    map_path: str | Path | None = None,
) -> dict[str, int]:
    """Write `dst` from recording `src`; returns the number of messages per Foxglove topic."""
    scene = SessionScene(
        candidates=local_candidates() if candidates == "replan" else None,
        map_xodr=recording_map(src, map_path),
        rejected=rejected,
    )
    context = foxglove.Context()
    fox = FoxgloveScene(context)
    writer = foxglove.open_mcap(
        str(dst), allow_overwrite=True, context=context, writer_options=MCAPWriteOptions(profile="")
    )
    try:
        for _schema, channel, message in read_messages(src):
            fox.log_all(scene.feed(channel.topic, message.data, message.log_time))
    finally:
        fox.close()
        writer.close()
    return dict(fox.counts)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `export` (its one format: `foxglove`)."""
    p = subparsers.add_parser("export", help="convert a recording for a viewer (paas export foxglove IN OUT)")
    p.add_argument("format", choices=("foxglove",), help="target format")
    p.add_argument("input", metavar="IN.mcap", help="recording of `paas record`")
    p.add_argument("output", metavar="OUT.mcap", help="MCAP file with Foxglove schemas (replaced if it exists)")
    p.add_argument(
        "--candidates",
        choices=("replan", "recorded"),
        default="replan",
        help="replan: recompute each request's candidates with the local planner (default); recorded: only "
        "candidates the replies carry",
    )
    p.add_argument("--rejected", action="store_true", help="also the infeasible candidates (files ~20x larger)")
    p.add_argument("--map", dest="map_path", help="OpenDRIVE file, when the recording has no map")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if not Path(args.input).is_file():
        print(f"paas export: no such file {args.input}", file=sys.stderr)
        return 2
    counts = export_foxglove(
        args.input, args.output, candidates=args.candidates, rejected=args.rejected, map_path=args.map_path
    )
    print(f"wrote {args.output}: " + ", ".join(f"{topic} {n}" for topic, n in sorted(counts.items())))
    return 0
