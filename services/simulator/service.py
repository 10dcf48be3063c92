"""The simulator service: one scenario run on one session, served over Zenoh.

Per session `sid` (keys from schemas.keys):
  queryables  `session_map(sid)` (MapReply: the town's OpenDRIVE text), `session_route(sid)` (Route);
  out         `session_route(sid)` once at start, `session_clock(sid)` (Tick) and
              `session_ground_truth(sid)` (GroundTruth) every 0.05 s tick, the navigation sensors
              `session_gnss(sid)` / `session_speedometer(sid)` / `session_imu(sid)` at their rates
              (schemas/navigation.py; the IMU last in a tick), `session_metrics(sid)` (Metrics,
              every `metrics_period_s` and the final one), all with CongestionControl.BLOCK;
  in          `session_agent_trajectory(sid)` (AgentCommand).
Lockstep (default): tick k+1 is simulated only once the agent's command for tick k arrived (or an earlier
command announced it holds for tick k: `AgentCommand.hold_ticks`) or
`agent_deadline_s` of wall time passed (then the tick counts late and the ego keeps following its last
trajectory); 0 waits forever, for bit-exact runs. In lockstep a frame is scored after it is
published, while the agent works on it (a frame the pipeline holds — answered by an announced hold at once,
else in ~1 ms — during the next frame's wait: `HeldFrames`), and when its answer takes longer than `prestep_after_s` the NPCs and
pedestrians take their next step while it waits (they react to the ego's state, not to its command:
`World.prestep`), so the answer only has the ego left to move (same states and scores, shorter critical path). Real-time mode paces
ticks on the wall clock and never waits. The run starts when the agent's liveliness token appears
and ends with the route.
"""

from __future__ import annotations

import json
import logging
import threading
import time

import msgspec

from paas import bus
from paas.log import setup_logging
from schemas import keys
from schemas.common import ErrorInfo
from schemas.navigation import GnssFix, ImuSample, SpeedSample
from schemas.session import AgentCommand, MapReply, Metrics
from services.planner.pipeline.held import HeldFrames
from services.simulator.config import SERVICE, SimulatorConfig
from services.simulator.run import SimRun
from services.simulator.world.scenario import ScenarioError, load_scenario
from services.simulator.world.world import DT

log = logging.getLogger("paas.simulator")


class CommandBox:
    """The newest AgentCommand per tick, and a wait for the answer to a given tick."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._latest: AgentCommand | None = None

    def put(self, command: AgentCommand) -> None:
        with self._cond:
            if self._latest is None or command.tick >= self._latest.tick:
                self._latest = command
            self._cond.notify_all()

    def wait_for(self, tick: int, timeout: float | None) -> AgentCommand | None:
        """The command answering `tick` (or a later one, or an earlier one whose `hold_ticks` cover it: the
        agent announced it holds that plan); None when `timeout` passed first."""
        with self._cond:
            ok = self._cond.wait_for(
                lambda: self._latest is not None and self._latest.tick + self._latest.hold_ticks >= tick, timeout
            )
            return self._latest if ok else None

    def latest(self) -> AgentCommand | None:
        with self._cond:
            return self._latest


def _wait_and_prestep(
    box: CommandBox, tick: int, deadline: float | None, prestep_after: float, run: SimRun
) -> AgentCommand | None:
    """The answer to `tick` (None past `deadline`); the NPCs' next step is taken meanwhile if it is slow.

    A quick answer (a held plan, ~1 ms) is not delayed by the prestep; a plan's wait (prediction and the
    planner, ~10 ms, one core left idle) hides it."""
    first = prestep_after if deadline is None else min(prestep_after, deadline)
    command = box.wait_for(tick, first)
    if command is not None:
        return command
    t0 = time.perf_counter()
    run.prestep()
    left = None if deadline is None else max(deadline - first - (time.perf_counter() - t0), 0.0)
    return box.wait_for(tick, left)


def _wait_for_agent(rt: bus.ServiceRuntime, service: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not rt.stopping and time.monotonic() < deadline:
        if bus.alive_instances(rt.session, service, timeout=0.5):
            return True
        time.sleep(0.05)
    return False


def _perception_sensors(run: SimRun, rt: bus.ServiceRuntime, config: SimulatorConfig) -> list:
    """(every k ticks, publish()) for the LiDAR and the camera when the config asks for them."""
    pubs = {"LidarSweep": rt.publisher(keys.session_lidar(run.session), block=True)} if config.lidar else {}
    if config.camera:
        pubs["CameraImage"] = rt.publisher(keys.session_camera(run.session), block=True)
    out = []
    for every, make in run.perception_sensors(lidar=config.lidar, camera=config.camera):

        def publish(make=make) -> None:
            msg = make()
            pubs[type(msg).__name__].put(msg)

        out.append((every, publish))
    return out


def run_session(run: SimRun, rt: bus.ServiceRuntime, config: SimulatorConfig) -> Metrics:
    """Serve and step `run` until the route ends or a stop is requested; returns the final metrics."""
    sid = run.session
    map_reply = bus.encode(MapReply(town=run.scenario.town, xodr=run.map_text()))
    route_bytes = bus.encode(run.route)

    def on_error(exc: BaseException) -> bytes:
        return bus.encode(MapReply(status="error", error=ErrorInfo(code="internal_error", message=str(exc))))

    rt.serve(keys.session_map(sid), lambda _payload: map_reply, on_error)
    rt.serve(keys.session_route(sid), lambda _payload: route_bytes, on_error)
    clock = rt.publisher(keys.session_clock(sid), block=True)
    truth = rt.publisher(keys.session_ground_truth(sid), block=True)
    nav_pubs = {
        GnssFix: rt.publisher(keys.session_gnss(sid), block=True),
        SpeedSample: rt.publisher(keys.session_speedometer(sid), block=True),
        ImuSample: rt.publisher(keys.session_imu(sid), block=True),
    }
    metrics_pub = rt.publisher(keys.session_metrics(sid), block=True)
    sensors = _perception_sensors(run, rt, config)
    rt.publisher(keys.session_route(sid), block=True).put(run.route)
    box = CommandBox()
    held = HeldFrames()

    def on_command(command: AgentCommand) -> None:
        box.put(command)
        if held.on_command(command):
            log.info(
                "the agent plans consecutive ticks: the NPCs are stepped after %g s of waiting", config.prestep_after_s
            )

    rt.subscribe(keys.session_agent_trajectory(sid), AgentCommand, on_command)
    token = rt.declare_alive()
    log.info(
        "session %s: %s seed %d, route %.0f m; alive at %s", sid, run.scenario.name, run.seed, run.route.length, token
    )
    if not _wait_for_agent(rt, config.agent_service, config.startup_timeout_s):
        log.error("no %s agent appeared within %g s", config.agent_service, config.startup_timeout_s)
    deadline = None if config.agent_deadline_s == 0 else config.agent_deadline_s
    every = max(1, round(config.metrics_period_s / DT))
    t_wall0 = time.perf_counter()
    while not run.finished and not rt.stopping:
        k = run.tick_index
        clock.put(run.tick(lockstep=config.lockstep))
        truth.put(run.ground_truth())
        for m in run.navigation():  # GNSS, speedometer, then IMU: an estimate follows each IMU sample
            nav_pubs[type(m)].put(m)
        for every_k, publish in sensors:
            if k % every_k == 0:
                publish()
        if config.lockstep:
            # Score frame k while the agent works on it (off the critical path); the frame that ends the
            # route is thus published as 'running' before the final 'finished' tick. A frame the pipeline
            # holds is answered at once (an announced hold) or in ~1 ms: step the NPCs first, so that its
            # answer finds them done, and leave its scoring to the next frame's wait (a plan's, ~10 ms): the
            # frame after the one that ends the route may then be published too (never scored: the keeper
            # stops at the end).
            if held.held(run.ground_truth()):
                run.prestep()
            else:
                run.score_pending()
                if run.finished:
                    break
            if k > 0 and k % every == 0:
                metrics_pub.put(run.metrics())
            command = _wait_and_prestep(box, k, deadline, config.prestep_after_s, run)
            late = command is None
            if late and run.keeper.late_ticks & (run.keeper.late_ticks + 1) == 0:
                log.warning(
                    "tick %d: no agent answer within %g s (late ticks so far %d)",
                    k,
                    deadline or 0,
                    run.keeper.late_ticks + 1,
                )
        else:
            command, late = box.latest(), False
            pause = t_wall0 + (k + 1) * DT / config.realtime_factor - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
        run.advance(command, late=late, defer_score=config.lockstep)
        if not config.lockstep and run.tick_index % every == 0:
            metrics_pub.put(run.metrics())
    final = run.metrics()
    final.wall_time = time.perf_counter() - t_wall0
    clock.put(run.tick(lockstep=config.lockstep))  # state 'finished' once the route ended
    metrics_pub.put(final)
    log.info(
        "session %s ended (%s): RC %.1f %%, IP %.3f, DS %.1f, %d late ticks, %.1f s sim in %.1f s",
        sid,
        final.end,
        final.route_completion,
        final.infraction_penalty,
        final.driving_score,
        final.late_ticks,
        final.sim_time,
        final.wall_time,
    )
    return final


def main(config: SimulatorConfig) -> int:
    """Run the scenario on the session until its route ends or SIGTERM / SIGINT; the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    try:
        scenario = load_scenario(config.scenario)
        run = SimRun(scenario, config.seed, session=config.session)
    except (ScenarioError, FileNotFoundError, OSError) as exc:
        log.error("%s", exc)
        return 2
    runtime = bus.ServiceRuntime(
        SERVICE, config.instance, connect=config.connect or None, connect_timeout=config.connect_timeout
    )
    with runtime as rt:
        final = run_session(run, rt, config)
    if config.results:
        with open(config.results, "w") as f:
            json.dump(msgspec.to_builtins(final), f, indent=2)
    return 0
