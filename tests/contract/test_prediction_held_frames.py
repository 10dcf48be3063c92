"""The prediction service over real Zenoh skips the frame after a freshly planned command (the pipeline holds it)."""

from __future__ import annotations

import time

import msgpack
import pytest

from paas import bus
from paas.maps.towns import maps_dir
from schemas import keys
from schemas.planner import Trajectory
from schemas.session import Actor, AgentCommand, EgoTruth, GroundTruth
from tests.support.prediction import prediction_on_town01

SID = "pred-held"
TRAJ = Trajectory(t=[0.0], x=[0.0], y=[0.0], yaw=[0.0], v=[0.0], a=[0.0], kappa=[0.0])


@pytest.mark.contract
@pytest.mark.timeout(60)
@pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}")
def test_the_frame_after_a_fresh_plan_is_not_predicted(town):
    road_map = town("Town01")
    lane = next(ln for ln in road_map.lanes.values() if ln.type == "driving" and not ln.in_junction)
    x, y, h = float(lane.x[0]), float(lane.y[0]), float(lane.heading[0])
    with prediction_on_town01(SID, "pred-h") as (s, got):

        def frame(tick: int) -> None:
            actors = [Actor(id="car", kind="vehicle", x=x, y=y, yaw=h, v=8.0)]
            ego = EgoTruth(x=x - 30.0, y=y, yaw=h, v=0.0)
            bus.publish(s, keys.session_ground_truth(SID), GroundTruth(session=SID, tick=tick, stamp=0.05 * tick, ego=ego, actors=actors), block=True)  # fmt: skip

        def command(tick: int, note: str = "") -> None:
            cmd = AgentCommand(session=SID, tick=tick, stamp=0.05 * tick, trajectory=TRAJ, note=note)
            bus.publish(s, keys.session_agent_trajectory(SID), cmd, block=True)
            time.sleep(0.3)  # delivered before the next frame (in lockstep the simulator steps in between)

        frame(0)
        ticks = [msgpack.unpackb(got.get(timeout=15.0), raw=False)["tick"]]
        command(0)  # a fresh plan for tick 0: the pipeline holds it for tick 1
        frame(1)
        command(1, note="held until the next replan")
        frame(2)  # planned again: predicted
        ticks.append(msgpack.unpackb(got.get(timeout=15.0), raw=False)["tick"])
        time.sleep(0.5)
        while not got.empty():
            ticks.append(msgpack.unpackb(got.get_nowait(), raw=False)["tick"])
    assert ticks == [0, 2]
