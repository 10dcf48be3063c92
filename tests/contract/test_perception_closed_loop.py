"""The closed loop over Zenoh on perception: simulator (LiDAR + camera) -> perception -> prediction + pipeline.

One recorded run of red_light_queue with every service a real process: the ego stops for the red light
behind the queue with no infraction, and the recording shows that the agent planned around what perception
reported, not around ground truth: every obstacle in its plan requests is a perception track, the
prediction service predicted tracks, and the red-light stop came from the camera's observation."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from paas.maps.towns import maps_dir
from schemas.camera import LightObservations
from schemas.perception import TrackedObjects
from schemas.planner import PlanRequest
from schemas.session import GroundTruth, PredictionSet
from services.recorder.core import messages_of_type
from services.simulator.evaluation import resolve, run_on_bus
from tests.support.processes import Router, ServiceProcess

pytestmark = [
    pytest.mark.contract,
    pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}"),
]


@pytest.mark.timeout(420)
def test_red_light_queue_on_perception_over_zenoh(router: Router, planner: ServiceProcess, tmp_path: Path) -> None:
    ((path, scenario),) = resolve(["red_light_queue"])
    out = tmp_path / "perception.mcap"
    m = run_on_bus(
        router.endpoint, path, scenario, 1, "planner", timeout=360.0, record=(out, router.watch), perception=True
    )
    assert m.end == "completed", m
    assert m.infractions == [], m.infractions
    assert m.late_ticks == 0, "lockstep: every tick answered"

    tracks = messages_of_type(out, TrackedObjects)
    truth = messages_of_type(out, GroundTruth)
    # one track list per 10 Hz sweep, less the sweeps a busy service skipped (the newest sweep wins)
    assert len(tracks) >= 0.5 * len(truth) / 2, (len(tracks), len(truth))
    assert all(t.status == "ok" and t.pose_source == "localization" for t in tracks[10:]), "tracks on the estimate"
    track_ids = {o.id for t in tracks for o in t.objects}
    truth_ids = {a.id for g in truth for a in g.actors}
    assert track_ids and not track_ids & truth_ids, "track ids are perception's own"

    requests = messages_of_type(out, PlanRequest)
    obstacle_ids = Counter(str(o.id) for r in requests for o in r.obstacles)
    assert sum(obstacle_ids.values()) > 0, "the queue ahead is in the requests"
    assert set(obstacle_ids) <= track_ids, f"every obstacle a track: {set(obstacle_ids) - track_ids}"

    preds = messages_of_type(out, PredictionSet)
    assert preds and Counter(p.source for p in preds).most_common(1)[0][0] == "perception"

    lights = messages_of_type(out, LightObservations)
    assert any(o.state == "red" for ob in lights for o in ob.observations), "the camera saw the red light"
    assert any(s.kind == "red_light" for r in requests for s in r.stops), "and the pipeline stopped for it"
