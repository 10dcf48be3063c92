"""The prediction service: the session's object list in, a PredictionSet out, every frame.

Subscribes to `session_ground_truth(sid)` (the frame clock, the ego and, without perception, the
actors and lights) and, with `objects_source` perception (auto: whenever a perception service runs), to
`session_tracks(sid)` / `session_light_observations(sid)`, whose newest outputs then replace the frame's
actors and lights (:func:`services.perception.world_view.perceived_frame`; no prediction from tracks
older than `max_input_age_s`); fetches the map from `session_map(sid)`, and publishes `PredictionSet`
(`source` says which objects) on `session_predictions(sid)` (BLOCK) for the newest frame; bad objects are
skipped and counted in `skipped`, never a crash. Liveliness token `keys.alive("prediction", instance)`
once the map is loaded.

With `skip_held_frames` it also subscribes to `session_agent_trajectory(sid)` and does not predict a frame
whose previous frame got a freshly planned command (status ok, no note): the pipeline holds that plan for the
next frame (its replan period, 0.1 s, spans two 0.05 s ticks) and reads no predictions for it, as the
in-process loop predicts only the frames it plans. Should the pipeline plan such a frame after all (a replan
period of one tick), skipping turns itself off for the session.
"""

from __future__ import annotations

import logging
import threading
import time

from paas import bus
from paas.log import setup_logging
from schemas import keys
from schemas.camera import LightObservations
from schemas.perception import TrackedObjects
from schemas.session import AgentCommand, GroundTruth, ObjectPrediction, PredictionSet
from services.perception.world_view import PerceptionFeed
from services.planner.pipeline.held import HeldFrames
from services.prediction.config import SERVICE, PredictionConfig
from services.prediction.predictor import Predictor

log = logging.getLogger("paas.prediction")


def prediction_set(
    predictor: Predictor, gt: GroundTruth, horizon: float, dt: float, source: str = "ground_truth"
) -> PredictionSet:
    """The wire message for one frame (pure)."""
    kinds = {a.id: a.kind for a in gt.actors}
    hyps = predictor.predict(gt, horizon=horizon, dt=dt)
    objects = [ObjectPrediction(id=str(i), kind=kinds.get(str(i), "vehicle"), predictions=p) for i, p in hyps.items()]
    skipped = {k: int(v) for k, v in predictor.stats.items() if k.startswith(("skipped", "bad"))}
    return PredictionSet(
        session=gt.session, tick=gt.tick, stamp=gt.stamp, source=source, objects=objects, skipped=skipped
    )


def main(config: PredictionConfig) -> int:
    """Predict for `config.session` until SIGTERM / SIGINT; the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    runtime = bus.ServiceRuntime(
        SERVICE, config.instance, connect=config.connect or None, connect_timeout=config.connect_timeout
    )
    with runtime as rt:
        try:
            road_map = bus.fetch_road_map(
                rt,
                config.session,
                timeout=config.map_timeout_s,
                deadline=time.monotonic() + config.startup_timeout_s,
            )
        except TimeoutError as exc:
            log.error("%s (within %g s)", exc, config.startup_timeout_s)
            return 1
        if road_map is None:
            return 0
        predictor = Predictor(road_map)
        out = rt.publisher(keys.session_predictions(config.session), block=True)
        latest: list[GroundTruth | None] = [None]
        # lights optional here: NPCs' lights are not seen anyway (only the ego's next junction is)
        feed = PerceptionFeed(max_age_s=config.max_input_age_s, lights=False)
        use_perception = [config.objects_source == "perception"]
        stale = [0]
        held = HeldFrames(config.skip_held_frames)
        ready = threading.Condition()

        def on_gt(gt: GroundTruth) -> None:
            with ready:
                latest[0] = gt
                ready.notify()

        def work() -> None:
            while not rt.stopping:
                with ready:
                    ready.wait_for(lambda: latest[0] is not None or rt.stopping, timeout=0.2)
                    gt, latest[0] = latest[0], None
                if gt is not None and not held.held(gt):
                    source = "ground_truth"
                    if use_perception[0]:
                        seen = feed.frame(gt)
                        if isinstance(seen, str):
                            stale[0] += 1
                            if stale[0] & (stale[0] - 1) == 0:
                                log.warning("tick %d: no prediction (%s; %d so far)", gt.tick, seen, stale[0])
                            continue
                        gt, source = seen, "perception"
                    try:
                        out.put(prediction_set(predictor, gt, config.horizon_s, config.dt_s, source))
                    except Exception:
                        log.exception("tick %d: prediction failed", gt.tick)

        if config.objects_source != "ground_truth":

            def arrives() -> None:
                if not use_perception[0]:
                    log.info("perception outputs arrive: predicting tracked objects")
                    use_perception[0] = True

            def on_tracks(msg: TrackedObjects) -> None:
                feed.on_tracks(msg)
                arrives()

            def on_lights(msg: LightObservations) -> None:
                feed.on_lights(msg)
                arrives()

            rt.subscribe(keys.session_tracks(config.session), TrackedObjects, on_tracks)
            rt.subscribe(keys.session_light_observations(config.session), LightObservations, on_lights)
            if config.objects_source == "auto" and bus.alive_instances(rt.session, "perception", timeout=1.0):
                use_perception[0] = True
        if config.skip_held_frames:

            def on_command(cmd: AgentCommand) -> None:
                if held.on_command(cmd):
                    log.info("the pipeline plans consecutive frames: predicting every frame")

            rt.subscribe(keys.session_agent_trajectory(config.session), AgentCommand, on_command)
        rt.subscribe(keys.session_ground_truth(config.session), GroundTruth, on_gt)
        worker = threading.Thread(target=work, name="prediction-worker", daemon=True)
        worker.start()
        log.info("predicting for session %s, alive at %s", config.session, rt.declare_alive())
        rt.wait()
        worker.join(timeout=2.0)
        log.info("frames held by the pipeline, not predicted: %d", held.skipped)
    return 0
