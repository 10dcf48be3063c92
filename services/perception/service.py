"""The perception service: LiDAR sweeps in, detections and tracked objects out, every sweep.

Subscribes to `session_lidar(sid)` (LidarSweep) and to the ego pose: `session_ground_truth(sid)`
(the ego's true pose) or, with `pose_source = "localization"`, `session_ego_estimate(sid)`; each sweep is
processed by the pure core (:class:`~services.perception.pipeline.Perception`) with the pose at its
`stamp_end` (:class:`~services.perception.poses.PoseBuffer`, waiting up to `pose_wait_s` for it), and
`Detections` / `TrackedObjects` are published on `session_detections(sid)` / `session_tracks(sid)` (BLOCK).
Only the newest sweep is worked on (older ones waiting are dropped and counted). A sweep that does not
decode is counted by the subscriber; one whose points are wrong, or that has no pose, is answered with
`status: "error"` messages (`invalid_value`) and counted; the service keeps running. Liveliness token
`keys.alive("perception", instance)` once subscribed.
"""

from __future__ import annotations

import logging
import threading
import time

import msgspec

from paas import bus
from paas.log import setup_logging
from schemas import keys
from schemas.common import ErrorInfo
from schemas.perception import Detections, LidarSweep, PointsError, TrackedObjects
from schemas.session import GroundTruth
from services.perception.config import SERVICE, PerceptionConfig
from services.perception.detector import DetectorConfig
from services.perception.pipeline import Perception
from services.perception.poses import PoseBuffer
from services.perception.tracker import TrackerConfig

log = logging.getLogger("paas.perception")


def error_messages(sweep: LidarSweep, code: str, message: str) -> tuple[Detections, TrackedObjects]:
    """The `status: "error"` answers to a rejected sweep (pure)."""
    err = ErrorInfo(code=code, message=message)  # type: ignore[arg-type]
    common = {"session": sweep.session, "tick": sweep.tick, "stamp": sweep.stamp_end, "status": "error", "error": err}
    return Detections(**common), TrackedObjects(**common)


class Worker:
    """Newest-sweep-wins processing loop around the pure core; `stats` counts what happened."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.config = config
        self.core = Perception(  # a learned detector's weights load here: missing or corrupt ones fail at start
            DetectorConfig(max_range=config.max_range, kind=config.detector, weights=config.weights),
            TrackerConfig(confirm_hits=config.confirm_hits, max_misses=config.max_misses),
        )
        self.poses = PoseBuffer()
        self.cond = threading.Condition()
        self.pending: LidarSweep | None = None
        self.stats = {"sweeps": 0, "published": 0, "dropped": 0, "bad_points": 0, "no_pose": 0, "failed": 0}

    def on_sweep(self, sweep: LidarSweep) -> None:
        with self.cond:
            if self.pending is not None:
                self.stats["dropped"] += 1
            self.pending = sweep
            self.stats["sweeps"] += 1
            self.cond.notify_all()

    def on_pose(self, stamp: float, x: float, y: float, yaw: float) -> None:
        with self.cond:
            self.poses.add(stamp, x, y, yaw)
            self.cond.notify_all()

    def next_sweep(self, stopping) -> LidarSweep | None:
        with self.cond:
            self.cond.wait_for(lambda: self.pending is not None or stopping(), timeout=0.2)
            sweep, self.pending = self.pending, None
            return sweep

    def handle(self, sweep: LidarSweep, stopping) -> tuple[Detections, TrackedObjects]:
        """Wait for the sweep's pose, run the core; error messages for a bad sweep or a missing pose."""
        deadline = time.monotonic() + self.config.pose_wait_s
        with self.cond:
            pose = self.poses.at(sweep.stamp_end)
            while pose is None and not stopping() and time.monotonic() < deadline:
                self.cond.wait(timeout=max(deadline - time.monotonic(), 0.0))
                pose = self.poses.at(sweep.stamp_end)
        if pose is None:
            self.stats["no_pose"] += 1
            return error_messages(sweep, "invalid_value", f"no ego pose at stamp {sweep.stamp_end:.3f} s")
        try:
            dets, tracks = self.core.process(sweep, pose, pose_source=self.config.pose_source)  # type: ignore[arg-type]
            return msgspec.structs.replace(dets, detector=self.core.detector.name), tracks
        except PointsError as exc:
            self.stats["bad_points"] += 1
            return error_messages(sweep, "invalid_value", f"points: {exc}")
        except Exception as exc:
            self.stats["failed"] += 1
            log.exception("tick %d: perception failed", sweep.tick)
            return error_messages(sweep, "internal_error", f"{type(exc).__name__}: {exc}")


def main(config: PerceptionConfig) -> int:
    """Perceive for `config.session` until SIGTERM / SIGINT; the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    worker = Worker(config)  # before connecting: missing or corrupt detector weights fail here, with the path
    runtime = bus.ServiceRuntime(
        SERVICE, config.instance, connect=config.connect or None, connect_timeout=config.connect_timeout
    )
    with runtime as rt:
        det_out = rt.publisher(keys.session_detections(config.session), block=True)
        trk_out = rt.publisher(keys.session_tracks(config.session), block=True)

        def stopping() -> bool:
            return rt.stopping

        def work() -> None:
            while not rt.stopping:
                sweep = worker.next_sweep(stopping)
                if sweep is None:
                    continue
                dets, tracks = worker.handle(sweep, stopping)
                det_out.put(dets)
                trk_out.put(tracks)
                worker.stats["published"] += 1

        if config.pose_source == "localization":
            from schemas.navigation import EgoEstimate

            def on_estimate(est: EgoEstimate) -> None:
                if est.status == "ok":
                    worker.on_pose(est.stamp, est.x, est.y, est.yaw)

            rt.subscribe(keys.session_ego_estimate(config.session), EgoEstimate, on_estimate)
        else:

            def on_gt(gt: GroundTruth) -> None:
                worker.on_pose(gt.stamp, gt.ego.x, gt.ego.y, gt.ego.yaw)

            rt.subscribe(keys.session_ground_truth(config.session), GroundTruth, on_gt)
        sub = rt.subscribe(keys.session_lidar(config.session), LidarSweep, worker.on_sweep)
        thread = threading.Thread(target=work, name="perception-worker", daemon=True)
        thread.start()
        log.info(
            "perceiving for session %s (pose: %s), alive at %s", config.session, config.pose_source, rt.declare_alive()
        )
        rt.wait(tick=lambda: log.info("stats %s, undecodable sweeps %d", worker.stats, sub.decode_errors), every=30.0)
        thread.join(timeout=2.0)
    return 0
