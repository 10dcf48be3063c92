"""The prediction service: the session's object list in, a PredictionSet out, every frame.

Subscribes to `session_ground_truth(sid)` (ground truth until perception exists), fetches the map
from `session_map(sid)`, and publishes `PredictionSet` on `session_predictions(sid)` (BLOCK) for the
newest frame; bad objects are skipped and counted in `skipped`, never a crash. Liveliness token
`keys.alive("prediction", instance)` once the map is loaded.
"""

from __future__ import annotations

import logging
import threading
import time

from paas import bus
from paas.log import setup_logging
from paas.maps import RoadMap, parse_xodr
from schemas import keys
from schemas.session import GroundTruth, MapReply, MapRequest, ObjectPrediction, PredictionSet
from services.prediction.config import SERVICE, PredictionConfig
from services.prediction.predictor import Predictor

log = logging.getLogger("paas.prediction")


def prediction_set(predictor: Predictor, gt: GroundTruth, horizon: float, dt: float) -> PredictionSet:
    """The wire message for one frame (pure)."""
    kinds = {a.id: a.kind for a in gt.actors}
    hyps = predictor.predict(gt, horizon=horizon, dt=dt)
    objects = [ObjectPrediction(id=str(i), kind=kinds.get(str(i), "vehicle"), predictions=p) for i, p in hyps.items()]
    skipped = {k: int(v) for k, v in predictor.stats.items() if k.startswith(("skipped", "bad"))}
    return PredictionSet(session=gt.session, tick=gt.tick, stamp=gt.stamp, objects=objects, skipped=skipped)


def _fetch_map(rt: bus.ServiceRuntime, config: PredictionConfig) -> RoadMap | None:
    deadline = time.monotonic() + config.startup_timeout_s
    while not rt.stopping and time.monotonic() < deadline:
        try:
            (reply,) = bus.query(
                rt.session, keys.session_map(config.session), MapRequest(), MapReply, timeout=config.map_timeout_s
            )[:1]
            if reply.status == "ok" and reply.xodr:
                return RoadMap(parse_xodr(reply.xodr))
        except bus.BusError as exc:
            log.info("waiting for the map: %s", exc)
        time.sleep(0.2)
    return None


def main(config: PredictionConfig) -> int:
    """Predict for `config.session` until SIGTERM / SIGINT; the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    runtime = bus.ServiceRuntime(
        SERVICE, config.instance, connect=config.connect or None, connect_timeout=config.connect_timeout
    )
    with runtime as rt:
        road_map = _fetch_map(rt, config)
        if road_map is None:
            log.error("no map for session %s within %g s", config.session, config.startup_timeout_s)
            return 1
        predictor = Predictor(road_map)
        out = rt.publisher(keys.session_predictions(config.session), block=True)
        latest: list[GroundTruth | None] = [None]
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
                if gt is not None:
                    try:
                        out.put(prediction_set(predictor, gt, config.horizon_s, config.dt_s))
                    except Exception:
                        log.exception("tick %d: prediction failed", gt.tick)

        rt.subscribe(keys.session_ground_truth(config.session), GroundTruth, on_gt)
        worker = threading.Thread(target=work, name="prediction-worker", daemon=True)
        worker.start()
        log.info("predicting for session %s, alive at %s", config.session, rt.declare_alive())
        rt.wait()
        worker.join(timeout=2.0)
    return 0
