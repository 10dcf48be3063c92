"""JSON Schema files generated from the msgspec definitions (the single source of truth).

`python -m schemas.jsonschema_export` rewrites schemas/jsonschema/*.json; a test fails when the
committed files drift from the definitions. Each file is a standalone JSON Schema (2020-12) with
`$defs`, so any language can validate messages decoded with a plain msgpack library.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import msgspec

from schemas import camera, navigation, perception, planner, session
from schemas.common import ERROR_CODES, SCHEMA_VERSION

OUT_DIR = Path(__file__).resolve().parent / "jsonschema"

MESSAGES: dict[str, type] = {
    "plan_request": planner.PlanRequest,
    "plan_reply": planner.PlanReply,
    "session_tick": session.Tick,
    "session_ground_truth": session.GroundTruth,
    "session_route": session.Route,
    "session_map_request": session.MapRequest,
    "session_map_reply": session.MapReply,
    "session_agent_command": session.AgentCommand,
    "session_metrics": session.Metrics,
    "session_predictions": session.PredictionSet,
    "session_lidar": perception.LidarSweep,
    "session_detections": perception.Detections,
    "session_tracks": perception.TrackedObjects,
    "session_camera": camera.CameraImage,
    "session_light_observations": camera.LightObservations,
    "session_gnss": navigation.GnssFix,
    "session_imu": navigation.ImuSample,
    "session_speedometer": navigation.SpeedSample,
    "session_ego_estimate": navigation.EgoEstimate,
}
"""File stem -> message type. Every message on the bus is listed here."""


def schema_of(name: str, message_type: type) -> dict:
    """The JSON Schema document of one message type."""
    doc = msgspec.json.schema(message_type)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"urn:paas:schema:{name}:v{SCHEMA_VERSION}",
        "title": message_type.__name__,
        "x-paas-schema-version": SCHEMA_VERSION,
        "x-paas-error-codes": list(ERROR_CODES),
        **doc,
    }


def render(name: str, message_type: type) -> str:
    return json.dumps(schema_of(name, message_type), indent=2, sort_keys=True) + "\n"


def write_all(out_dir: Path = OUT_DIR) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, t in MESSAGES.items():
        path = out_dir / f"{name}.json"
        path.write_text(render(name, t))
        written.append(path)
    return written


if __name__ == "__main__":
    for p in write_all(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT_DIR):
        print(p)
