"""The prediction service over real Zenoh: ground truth in, a PredictionSet out, decoded with plain msgpack."""

from __future__ import annotations

import math

import msgpack
import pytest

from paas import bus
from paas.maps.towns import maps_dir
from schemas import keys
from schemas.session import Actor, EgoTruth, GroundTruth
from tests.support.prediction import prediction_on_town01

SID = "pred-contract"


@pytest.mark.contract
@pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}")
def test_ground_truth_in_predictions_out(town):
    road_map = town("Town01")
    lane = next(
        ln for ln in road_map.lanes.values() if ln.type == "driving" and ln.distance[-1] > 40.0 and not ln.in_junction
    )
    x, y, h = float(lane.x[5]), float(lane.y[5]), float(lane.heading[5])
    with prediction_on_town01(SID, "pred-1") as (s, got):
        actors = [
            Actor(id="car", kind="vehicle", x=x, y=y, yaw=h, v=8.0),
            Actor(id="walker", kind="pedestrian", x=x + 5.0, y=y + 5.0, yaw=0.0, v=1.2, length=0.5, width=0.5),
            Actor(id="broken", kind="vehicle", x=math.nan, y=0.0, yaw=0.0, v=1.0),
        ]
        gt = GroundTruth(session=SID, tick=3, stamp=0.15, ego=EgoTruth(x=x - 30.0, y=y, yaw=h, v=0.0), actors=actors)
        bus.publish(s, keys.session_ground_truth(SID), gt, block=True)
        msg = msgpack.unpackb(got.get(timeout=15.0), raw=False)
    assert msg["version"] == 1 and msg["tick"] == 3 and msg["stamp"] == pytest.approx(0.15)
    by_id = {o["id"]: o for o in msg["objects"]}
    assert set(by_id) == {"car", "walker"}, "the NaN object is skipped, not predicted"
    assert sum(msg["skipped"].values()) == 1
    hyps = by_id["car"]["predictions"]
    assert hyps and abs(sum(p["probability"] for p in hyps) - 1.0) < 1e-6
    first = hyps[0]
    assert first["x"][0] == pytest.approx(x) and first["dt"] == pytest.approx(0.1) and len(first["x"]) == 51
    walker = by_id["walker"]["predictions"][0]
    assert walker["x"][-1] == pytest.approx(x + 5.0 + 1.2 * 5.0, abs=1e-6), "pedestrians: constant velocity"
