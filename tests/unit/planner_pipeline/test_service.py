"""The pipeline adapter over a real in-process Zenoh router: a fake simulator, a real planner, never silence."""

from __future__ import annotations

import contextlib
import math
import queue
import socket
import threading
import time

import pytest

from paas import bus
from paas.maps import plan_route
from schemas import keys
from schemas.planner import PlanReply, PlanRequest
from schemas.session import AgentCommand, EgoTruth, GroundTruth, MapReply, Tick
from services.planner.core.api import handle_plan_bytes
from services.planner.pipeline.config import PipelineConfig
from services.planner.pipeline.core import to_session_route
from services.planner.pipeline.service import Pipeline, load_road_map

SID = "pipe-test"
ROAD = """<?xml version="1.0" encoding="UTF-8"?>
<OpenDRIVE>
  <header revMajor="1" revMinor="4" name="straight" vendor="paas"/>
  <road id="1" length="300" junction="-1">
    <link/>
    <type s="0" type="town"><speed max="30" unit="km/h"/></type>
    <planView><geometry s="0" x="0" y="0" hdg="0" length="300"><line/></geometry></planView>
    <lanes><laneSection s="0">
      <left><lane id="1" type="driving" level="false"><link/><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></left>
      <center><lane id="0" type="none" level="false"/></center>
      <right><lane id="-1" type="driving" level="false"><link/><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane></right>
    </laneSection></lanes>
  </road>
</OpenDRIVE>
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_road_map_loads_from_text():
    road_map = load_road_map(ROAD)
    assert len(road_map.lanes) == 2


@pytest.fixture
def bench():
    """Router, simulator-side session (map + route queryables), planner session; closed at the end."""
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    router = bus.open_session(mode="router", listen=[endpoint])
    sim = bus.open_session([endpoint], connect_timeout=5.0)
    planner = bus.open_session([endpoint], connect_timeout=5.0)
    road_map = load_road_map(ROAD)
    route = to_session_route(plan_route(road_map, (5.0, -1.75, 0.0), (250.0, -1.75)), SID, "straight")
    sim_served = [
        bus.serve(sim, keys.session_map(SID), lambda _: bus.encode(MapReply(town="straight", xodr=ROAD)), _err),
        bus.serve(sim, keys.session_route(SID), lambda _: bus.encode(route), _err),
    ]
    plan_served = bus.serve(planner, keys.PLANNER_PLAN, handle_plan_bytes, _err)
    got: dict[str, queue.Queue] = {"cmd": queue.Queue(), "req": queue.Queue(), "rep": queue.Queue()}
    subs = [
        bus.subscribe(sim, keys.session_agent_trajectory(SID), AgentCommand, got["cmd"].put),
        bus.subscribe(sim, keys.session_planner_request(SID), PlanRequest, got["req"].put),
        bus.subscribe(sim, keys.session_planner_reply(SID), PlanReply, got["rep"].put),
    ]
    yield {"endpoint": endpoint, "sim": sim, "planner": planner, "route": route, "got": got}
    for s in subs:
        with contextlib.suppress(Exception):
            s.undeclare()
    for served in [*sim_served, plan_served]:
        served.close()
    for session in (planner, sim, router):
        with contextlib.suppress(Exception):
            session.close()


def _err(exc: BaseException) -> bytes:
    return bus.encode(MapReply(status="error"))


def _wait_alive(session, timeout=10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if "pipe-1" in bus.alive_instances(session, "pipeline", timeout=0.5):
            return
        time.sleep(0.05)
    raise AssertionError("the pipeline never declared its liveliness token")


def _frame(tick: int, stamp: float, x: float = 10.0, v: float = 8.0) -> GroundTruth:
    return GroundTruth(session=SID, tick=tick, stamp=stamp, ego=EgoTruth(x=x, y=-1.75, yaw=0.0, v=v))


def test_pipeline_answers_every_frame_with_a_plan_or_a_braking_fallback(bench):
    config = PipelineConfig(session=SID, connect=[bench["endpoint"]], instance="pipe-1", planner_timeout_s=2.0)
    runtime = bus.ServiceRuntime("pipeline", "pipe-1", connect=[bench["endpoint"]], connect_timeout=5.0)
    reasons: list[str] = []

    def run() -> None:
        with runtime as rt:
            reasons.append(Pipeline(config, rt).run())

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        sim, got = bench["sim"], bench["got"]
        _wait_alive(sim)
        clock, truth = keys.session_clock(SID), keys.session_ground_truth(SID)

        # A normal frame: planned by the real planner, recorded, commanded.
        bus.publish(sim, clock, Tick(session=SID, tick=1, stamp=0.05))
        bus.publish(sim, truth, _frame(1, 0.05))
        cmd = got["cmd"].get(timeout=10.0)
        assert (cmd.tick, cmd.status, cmd.source, cmd.stamp) == (1, "ok", "planner", 0.05)
        req, rep = got["req"].get(timeout=5.0), got["rep"].get(timeout=5.0)
        assert req.request_id == rep.request_id == f"{SID}-1"
        assert cmd.trajectory.x == rep.trajectory.x
        assert req.desired_speed == pytest.approx(30 / 3.6)

        # In lockstep the plan announced it is held for the next frame (replan period 0.1 s, ticks of
        # 0.05 s): that frame is answered by the plan's own command, nothing more is sent for it.
        assert cmd.hold_ticks == 1
        bus.publish(sim, clock, Tick(session=SID, tick=2, stamp=0.10))
        bus.publish(sim, truth, _frame(2, 0.10))
        with pytest.raises(queue.Empty):
            got["cmd"].get(timeout=0.5)
        assert got["req"].empty()

        # Stale ground truth against the clock: a braking fallback, no request.
        bus.publish(sim, clock, Tick(session=SID, tick=40, stamp=2.0))
        time.sleep(0.3)  # the clock and the frame travel on different keys: let the clock arrive first
        bus.publish(sim, truth, _frame(3, 0.15))
        cmd = got["cmd"].get(timeout=10.0)
        assert (cmd.tick, cmd.status, cmd.mode) == (3, "fallback", "emergency_stop")
        assert "stale" in cmd.note and cmd.trajectory.v[-1] == 0.0
        assert got["req"].empty()

        # No planner on the bus: still an answer, braking.
        bench["planner"].close()
        time.sleep(0.2)
        bus.publish(sim, clock, Tick(session=SID, tick=41, stamp=2.05))
        bus.publish(sim, truth, _frame(41, 2.05, x=12.0))
        cmd = got["cmd"].get(timeout=10.0)
        assert (cmd.tick, cmd.status, cmd.source) == (41, "fallback", "pipeline")
        assert "planner" in cmd.note
        assert math.isclose(cmd.trajectory.v[0], 8.0) and cmd.trajectory.v[-1] == 0.0
        assert got["req"].get(timeout=5.0).request_id == f"{SID}-41"  # the request is recorded anyway

        # The session ends: the pipeline stops by itself.
        bus.publish(sim, clock, Tick(session=SID, tick=42, stamp=2.1, state="finished"))
        thread.join(timeout=10.0)
        assert not thread.is_alive() and reasons == ["session finished"]
    finally:
        runtime.request_stop("test over")
        thread.join(timeout=10.0)
