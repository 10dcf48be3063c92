"""The pipeline adapter: session inputs from Zenoh into PipelineCore, its requests to the planner, commands out.

Per session `sid` (keys from schemas.keys):
  in   `session_clock(sid)` (Tick: sim time for freshness, 'finished' ends the run),
       `session_ground_truth(sid)` (GroundTruth: one plan per frame, the newest when behind),
       `session_ego_estimate(sid)` (EgoEstimate: the ego state whenever the localization service runs,
       `ego_source`; each frame waits up to `estimate_wait_s` for the estimate of its stamp; the ego is
       held still while there is none or it has not converged),
       `session_tracks(sid)` / `session_light_observations(sid)` (TrackedObjects / LightObservations: the
       actors and traffic-light states whenever the perception service runs, `objects_source`; in lockstep
       a frame whose sweep is due waits up to `perception_wait_s` for them; missing or stale outputs
       make the agent brake),
       `session_predictions(sid)` (PredictionSet: in lockstep a planned frame waits up to `prediction_wait_s`
       for the set of its own stamp, once sets arrive; else the newest),
       `session_map(sid)` (queried once: MapReply.xodr parsed from text),
       `session_route(sid)` (subscribed, and queried at start-up);
  out  `session_planner_request(sid)` / `session_planner_reply(sid)` (every request and reply, for replays),
       `session_agent_trajectory(sid)` (AgentCommand, CongestionControl.BLOCK: one per frame, never silence:
       a braking fallback with status 'fallback' when the inputs are stale, the ego is off the route, or
       the planner errs or does not answer within `planner_timeout_s`; in lockstep a fresh plan's command
       announces the frames it will be held for (`hold_ticks`, PipelineAgent.announce_holds), and those
       frames' held answers, already known to the simulator, are not sent again).
Liveliness token `keys.alive("pipeline", instance)` once the map and route are loaded.
"""

from __future__ import annotations

import logging
import threading
import time

import msgspec

from paas import bus
from paas.log import setup_logging
from paas.maps import RoadMap, parse_xodr
from schemas import keys
from schemas.camera import LightObservations
from schemas.navigation import EgoEstimate
from schemas.perception import TrackedObjects
from schemas.planner import PlanReply, PlanRequest
from schemas.session import AgentCommand, GroundTruth, PredictionSet, Route, Tick
from services.perception.world_view import PerceptionFeed
from services.planner.client import PlannerClient, PlannerError
from services.planner.pipeline.agent import PipelineAgent
from services.planner.pipeline.baseline import baseline_plan
from services.planner.pipeline.config import SERVICE, PipelineConfig
from services.planner.pipeline.core import PipelineCore

log = logging.getLogger("paas.pipeline")


def load_road_map(xodr: str) -> RoadMap:
    """RoadMap from OpenDRIVE text (paas.maps parses XML text directly; no temp file needed)."""
    return RoadMap(parse_xodr(xodr))


class _Latest:
    """A one-slot mailbox: the newest GroundTruth wins; `skipped` counts frames overwritten unread."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: GroundTruth | None = None
        self.skipped = 0

    def put(self, item: GroundTruth) -> None:
        with self._cond:
            if self._item is not None:
                self.skipped += 1
            self._item = item
            self._cond.notify()

    def take(self, timeout: float) -> GroundTruth | None:
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout)
            item, self._item = self._item, None
            return item


class Pipeline:
    """The running adapter on one ServiceRuntime (`run` blocks until the runtime is asked to stop)."""

    def __init__(self, config: PipelineConfig, runtime: bus.ServiceRuntime) -> None:
        self.config = config
        self.rt = runtime
        self.sid = config.session
        self.clock: float | None = None
        self._route: Route | None = None
        self._route_new = threading.Event()
        self._latest = _Latest()
        self.core: PipelineCore | None = None
        self.road_map: RoadMap | None = None
        self.agent: PipelineAgent | None = None
        self._predictions: PredictionSet | None = None
        self._predictions_cond = threading.Condition()
        self.predictions_late = 0  # planned frames whose PredictionSet did not come within prediction_wait_s
        self._estimate: EgoEstimate | None = None
        self._estimate_cond = threading.Condition()
        self.use_estimate = config.ego_source == "estimate"
        self.feed = PerceptionFeed(max_age_s=config.perception_max_age_s, lights=config.perception_lights)
        self.use_perception = config.objects_source == "perception"
        self.lockstep = True
        self.tick_dt: float | None = None  # the session's tick length (Tick.dt), s
        self._covering: AgentCommand | None = None  # the last command sent that announced held frames

    # -- callbacks (Zenoh threads: never block) --------------------------------------------
    def _on_tick(self, tick: Tick) -> None:
        self.clock = tick.stamp if self.clock is None else max(self.clock, tick.stamp)
        self.lockstep = tick.lockstep
        self.tick_dt = tick.dt
        if tick.state == "finished" and self.config.exit_when_finished:
            self.rt.request_stop("session finished")

    def _on_route(self, route: Route) -> None:
        self._route = route
        self._route_new.set()

    def _on_predictions(self, ps: PredictionSet) -> None:
        with self._predictions_cond:
            if self._predictions is None or ps.stamp >= self._predictions.stamp:
                self._predictions = ps
            self._predictions_cond.notify_all()

    def _latest_predictions(self, gt: GroundTruth):
        """The PredictionSet of frame `gt` as {id: hypotheses} with its stamp (the core judges freshness).

        In lockstep, once predictions arrive, waits up to `prediction_wait_s` for the set of the frame's own
        stamp, as the in-process loop predicts the frame it plans (planning on the previous frame's set was
        seen to change outcomes: unprotected_left_turn seed 1 times out instead of completing); then the newest."""
        with self._predictions_cond:
            wait = self.config.prediction_wait_s if self.lockstep else 0.0
            if self._predictions is not None and wait > 0.0:
                ok = self._predictions_cond.wait_for(lambda: self._predictions.stamp >= gt.stamp - 1e-6, timeout=wait)
                if not ok:
                    self.predictions_late += 1
            ps = self._predictions
        if ps is None or ps.stamp > gt.stamp + 1e-9:
            return None
        return {o.id: o.predictions for o in ps.objects}, ps.stamp

    def _on_estimate(self, est: EgoEstimate) -> None:
        with self._estimate_cond:
            if self._estimate is None or est.stamp >= self._estimate.stamp:
                self._estimate = est
            if self.config.ego_source == "auto" and not self.use_estimate:
                log.info("localization estimates arrive: driving on the estimated ego state")
                self.use_estimate = True
            self._estimate_cond.notify_all()

    def _localize(self, gt: GroundTruth) -> EgoEstimate | None:
        """The estimate for frame `gt`: waits (bounded) for one stamped at or after it, else the newest."""
        with self._estimate_cond:
            self._estimate_cond.wait_for(
                lambda: self._estimate is not None and self._estimate.stamp >= gt.stamp - 1e-6,
                timeout=self.config.estimate_wait_s,
            )
            est = self._estimate
        return est if est is None or est.stamp <= gt.stamp + 1e-6 else None

    def _on_tracks(self, msg: TrackedObjects) -> None:
        self.feed.on_tracks(msg)
        self._perception_arrives()

    def _on_lights(self, msg: LightObservations) -> None:
        self.feed.on_lights(msg)
        self._perception_arrives()

    def _perception_arrives(self) -> None:
        if self.config.objects_source == "auto" and not self.use_perception:
            log.info("perception outputs arrive: planning around tracked objects and observed lights")
            self.use_perception = True

    def _perceive(self, gt: GroundTruth) -> GroundTruth | str:
        return self.feed.frame(gt, self.config.perception_wait_s if self.lockstep else 0.0)

    def _on_ground_truth(self, gt: GroundTruth) -> None:
        self._latest.put(gt)

    # -- start-up ------------------------------------------------------------------------------
    def _load(self, deadline: float) -> tuple[RoadMap | None, Route | None]:
        """The session's map and route (the route subscription may deliver it first), or None when stopped."""
        cfg, rt, sid = self.config, self.rt, self.sid
        road_map = bus.fetch_road_map(rt, sid, timeout=cfg.map_timeout_s, deadline=deadline)
        if road_map is None:
            return None, None
        log.info("map: %d lanes, %d signals", len(road_map.lanes), len(road_map.signals))
        route = self._route or bus.fetch_route(rt, sid, timeout=cfg.map_timeout_s, deadline=deadline)
        if self._route is None:
            self._route = route
        return road_map, self._route

    # -- per frame -----------------------------------------------------------------------------
    def handle(self, gt: GroundTruth) -> AgentCommand:
        """One frame: request, plan, command (published); returns the command sent."""
        if self._route_new.is_set():
            self._route_new.clear()
            route = self._route
            if route is not None and route != self.core.route:
                log.info("route changed: %d points, %.0f m", len(route.x), route.length)
                self.core = PipelineCore(self.road_map, route, self.config)
                self.agent.core = self.core
        self.agent.localize = self._localize if self.use_estimate else None
        self.agent.perceive = self._perceive if self.use_perception else None
        self.agent.announce_holds(self.tick_dt if self.lockstep else None)
        command = self.agent(gt, now=self.clock)
        cover = self._covering
        if cover is not None and cover.tick < command.tick <= cover.tick + cover.hold_ticks:
            if command.trajectory is cover.trajectory:  # the held plan: the simulator has it already
                return command
            log.warning("tick %d: answered otherwise than the hold announced at tick %d", command.tick, cover.tick)
        self.cmd_pub.put(command)
        self._covering = command if command.hold_ticks else None
        return command

    @property
    def counts(self) -> dict[str, int]:
        return self.agent.counts if self.agent is not None else dict.fromkeys(("frames", "planned", "fallback"), 0)

    def _work(self) -> None:
        while not self.rt.stopping:
            gt = self._latest.take(timeout=0.2)
            if gt is None:
                continue
            try:
                self.handle(gt)
            except Exception:
                log.exception("tick %d: could not answer", gt.tick)

    def _plan(self, request: PlanRequest) -> PlanReply:
        """Ask the planner; the request's bytes (encoded once) are published on the session while it plans,
        and the reply's bytes as they came."""
        payload = bus.encode(request)

        def sent() -> None:
            try:
                self.req_pub.put(payload)
            except Exception:
                log.exception("request %s: could not publish it", request.request_id)

        raw = self.planner.plan_raw(payload, timeout=self.config.planner_timeout_s, sent=sent)
        self.rep_pub.put(raw)
        try:
            return bus.decode(raw, PlanReply)
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            raise PlannerError(f"undecodable reply: {exc}") from exc

    # -- life cycle ------------------------------------------------------------------------------
    def run(self) -> str:
        """Subscribe, load map and route, declare alive, answer frames until stopped; returns the stop reason."""
        cfg, rt, sid = self.config, self.rt, self.sid
        rt.subscribe(keys.session_clock(sid), Tick, self._on_tick)
        rt.subscribe(keys.session_route(sid), Route, self._on_route)
        self.cmd_pub = rt.publisher(keys.session_agent_trajectory(sid), block=True)
        self.req_pub = rt.publisher(keys.session_planner_request(sid), block=True)
        self.rep_pub = rt.publisher(keys.session_planner_reply(sid), block=True)
        self.planner = PlannerClient(session=rt.session, timeout=cfg.planner_timeout_s)
        deadline = time.monotonic() + cfg.startup_timeout_s
        self.road_map, route = self._load(deadline)
        if self.road_map is None or route is None:
            return rt.stop_reason or "stopped during start-up"
        if route.session not in ("", sid):
            log.warning("route names session %r, expected %r", route.session, sid)
        self.core = PipelineCore(self.road_map, route, cfg)
        baseline = cfg.agent == "baseline"
        self.agent = PipelineAgent(
            self.core,
            baseline_plan if baseline else self._plan,
            fallback_decel=cfg.fallback_decel,
            on_request=self.req_pub.put if baseline else None,  # the planner's are published by _plan
            on_reply=self.rep_pub.put if baseline else None,
            predict=self._latest_predictions,
            hold_first=True,  # a held frame is answered at once, without waiting for the estimate or perception
        )
        log.info("route: %d points, %.0f m, %d lane changes", len(route.x), route.length, len(self.core.model.changes))
        rt.subscribe(keys.session_predictions(sid), PredictionSet, self._on_predictions)
        if cfg.ego_source != "ground_truth":
            rt.subscribe(keys.session_ego_estimate(sid), EgoEstimate, self._on_estimate)
            if cfg.ego_source == "auto" and bus.alive_instances(rt.session, "localization", timeout=1.0):
                self.use_estimate = True
        if cfg.objects_source != "ground_truth":
            rt.subscribe(keys.session_tracks(sid), TrackedObjects, self._on_tracks)
            rt.subscribe(keys.session_light_observations(sid), LightObservations, self._on_lights)
            if cfg.objects_source == "auto" and bus.alive_instances(rt.session, "perception", timeout=1.0):
                self.use_perception = True
        log.info("ego state from %s", "the localization estimate" if self.use_estimate else "ground truth (for now)")
        log.info("objects and lights from %s", "perception" if self.use_perception else "ground truth (for now)")
        rt.subscribe(keys.session_ground_truth(sid), GroundTruth, self._on_ground_truth)
        worker = threading.Thread(target=self._work, name="pipeline-worker", daemon=True)
        worker.start()
        token = rt.declare_alive()
        log.info("planning for session %s, alive at %s", sid, token)

        def report() -> None:
            log.info(
                "frames %s, skipped %d, predictions late %d, perception %s",
                self.counts,
                self._latest.skipped,
                self.predictions_late,
                self.feed.counts,
            )

        reason = rt.wait(tick=report, every=cfg.stats_interval)
        worker.join(timeout=max(2.0, cfg.planner_timeout_s + 1.0))
        log.info("stopping (%s): %s", reason, self.counts)
        return reason


def main(config: PipelineConfig) -> int:
    """Run the pipeline for `config.session` until SIGTERM / SIGINT or the session finishes; the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    runtime = bus.ServiceRuntime(
        SERVICE, config.instance, connect=config.connect or None, connect_timeout=config.connect_timeout
    )
    with runtime as rt:
        try:
            Pipeline(config, rt).run()
        except TimeoutError as exc:
            log.error("%s", exc)
            return 1
    return 0
