"""The perception service: LiDAR sweeps in, detections and tracked objects out; camera images in, light states out.

Per session `sid` (keys from schemas.keys), each input switchable (`lidar`, `camera`):

* **LiDAR** (`session_lidar`, LidarSweep): each sweep is processed by the pure core
  (:class:`~services.perception.pipeline.Perception`) with the ego pose at its `stamp_end`, and
  `Detections` / `TrackedObjects` are published on `session_detections` / `session_tracks` (BLOCK).
* **Camera** (`session_camera`, CameraImage): the map (`session_map`, MapRequest -> MapReply.xodr) and
  the route (`session_route`: queried at start-up, subscribed for changes, which rebuild the recogniser)
  are fetched first; each image is decoded and passed with the ego pose at its `stamp` to the
  traffic-light recogniser (:class:`~services.perception.lights.recognizer.LightRecognizer`), and
  `LightObservations` are published on `session_light_observations` (BLOCK).

The ego pose (:class:`~services.perception.poses.EgoPoses`, waiting up to `pose_wait_s` for the pose of a
frame's instant) comes from `session_ground_truth`, `session_ego_estimate`, or with `pose_source = auto`
(the default) from the estimate as soon as estimates arrive or a localization liveliness token exists,
ground truth before; every message's `pose_source` says which was used. Each input has its own worker
thread and works on the newest frame only (older ones waiting are dropped and counted), so a slow LiDAR
sweep never delays a light state. A frame that does not decode is counted by the subscriber; a bad sweep
or image (wrong points, corrupt JPEG, wrong size), or one with no pose, is answered with `status: "error"`
messages (`invalid_value`) and counted; the service keeps running. `latency` of the published messages is
the wall time from the frame's arrival to its answer. Missing or corrupt weights (refined or learned LiDAR detector,
traffic-light classifier) fail at start with the file's path. Liveliness token
`keys.alive("perception", instance)` once every enabled input is subscribed.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from pathlib import Path

import msgspec
import numpy as np

from paas import bus
from paas.log import setup_logging
from schemas import keys
from schemas.camera import CameraImage, ImageError, LightObservations, decode_image
from schemas.common import ErrorInfo
from schemas.perception import Detections, LidarSweep, PointsError, TrackedObjects
from schemas.session import GroundTruth, Route
from services.perception.config import SERVICE, PerceptionConfig
from services.perception.detector import DetectorConfig
from services.perception.pipeline import Perception
from services.perception.poses import EgoPoses
from services.perception.tracker import TrackerConfig

log = logging.getLogger("paas.perception")


def error_messages(sweep: LidarSweep, code: str, message: str, pose_source: str = "ground_truth"):
    """The `status: "error"` answers (Detections, TrackedObjects) to a rejected sweep (pure)."""
    err = ErrorInfo(code=code, message=message)  # type: ignore[arg-type]
    common = {"session": sweep.session, "tick": sweep.tick, "stamp": sweep.stamp_end, "status": "error", "error": err}
    return Detections(**common), TrackedObjects(**common, pose_source=pose_source)  # type: ignore[arg-type]


def light_error(image: CameraImage, code: str, message: str, pose_source: str = "ground_truth") -> LightObservations:
    """The `status: "error"` answer to a rejected camera image (pure)."""
    return LightObservations(
        session=image.session,
        tick=image.tick,
        stamp=image.stamp,
        pose_source=pose_source,  # type: ignore[arg-type]
        status="error",
        error=ErrorInfo(code=code, message=message),  # type: ignore[arg-type]
        state="unknown",
    )


def latency_stats(samples) -> dict[str, float]:
    """Median and 95th percentile (ms) of latencies in seconds; empty when there are none."""
    if not samples:
        return {}
    a = np.asarray(samples, dtype=float) * 1e3
    return {"median_ms": round(float(np.median(a)), 2), "p95_ms": round(float(np.percentile(a, 95)), 2)}


class _Newest:
    """A one-slot mailbox: the newest frame (with its arrival time) wins; `dropped` counts overwritten ones."""

    def __init__(self, cond: threading.Condition, stats: dict[str, int], received: str) -> None:
        self.cond, self.stats, self.received = cond, stats, received
        self.item = None

    def put(self, item) -> None:
        with self.cond:
            if self.item is not None:
                self.stats["dropped"] += 1
            self.item = (item, time.perf_counter())
            self.stats[self.received] += 1
            self.cond.notify_all()

    def take(self, stopping, timeout: float = 0.2):
        """(frame, arrival perf_counter) or None after `timeout` s."""
        with self.cond:
            self.cond.wait_for(lambda: self.item is not None or stopping(), timeout=timeout)
            item, self.item = self.item, None
            return item


class Worker:
    """Newest-sweep-wins LiDAR processing around the pure core; `stats` counts what happened."""

    def __init__(self, config: PerceptionConfig, poses: EgoPoses | None = None) -> None:
        self.config = config
        self.core = Perception(  # a learned detector's weights load here: missing or corrupt ones fail at start
            DetectorConfig(
                max_range=config.max_range,
                kind=config.detector,
                weights=config.weights if config.detector == "learned" else "",
                refine_weights=config.weights if config.detector == "refined" else "",
            ),
            TrackerConfig(confirm_hits=config.confirm_hits, max_misses=config.max_misses),
        )
        self.poses = poses if poses is not None else EgoPoses(config.pose_source)
        self.stats = {"sweeps": 0, "published": 0, "dropped": 0, "bad_points": 0, "no_pose": 0, "failed": 0}
        self.latencies: deque[float] = deque(maxlen=2000)
        self.inbox = _Newest(threading.Condition(), self.stats, "sweeps")

    def on_sweep(self, sweep: LidarSweep) -> None:
        self.inbox.put(sweep)

    def on_pose(self, stamp: float, x: float, y: float, yaw: float) -> None:
        """A ground-truth pose (tests and tools; the service feeds `poses` directly)."""
        self.poses.add_truth(stamp, x, y, yaw)

    def next_sweep(self, stopping) -> LidarSweep | None:
        item = self.inbox.take(stopping)
        return None if item is None else item[0]

    def handle(self, sweep: LidarSweep, stopping, received: float | None = None) -> tuple[Detections, TrackedObjects]:
        """Wait for the sweep's pose, run the core; error messages for a bad sweep or a missing pose."""
        received = time.perf_counter() if received is None else received
        pose, source = self.poses.wait_at(sweep.stamp_end, self.config.pose_wait_s, stopping)
        if pose is None:
            self.stats["no_pose"] += 1
            return error_messages(
                sweep, "invalid_value", f"no ego pose ({source}) at stamp {sweep.stamp_end:.3f} s", source
            )
        try:
            dets, tracks = self.core.process(sweep, pose, pose_source=source)  # type: ignore[arg-type]
        except PointsError as exc:
            self.stats["bad_points"] += 1
            return error_messages(sweep, "invalid_value", f"points: {exc}", source)
        except Exception as exc:
            self.stats["failed"] += 1
            log.exception("tick %d: perception failed", sweep.tick)
            return error_messages(sweep, "internal_error", f"{type(exc).__name__}: {exc}", source)
        latency = time.perf_counter() - received
        self.latencies.append(latency)
        return msgspec.structs.replace(dets, detector=self.core.detector.name), msgspec.structs.replace(
            tracks, latency=latency
        )


class LightWorker:
    """Newest-image-wins traffic-light recognition; the recogniser is rebuilt when the route changes.

    The classifier's weights load in the constructor (a missing file fails there, naming it); the map
    and the route are given later (:meth:`start`, :meth:`on_route`), once fetched from the bus.
    """

    def __init__(self, config: PerceptionConfig, poses: EgoPoses | None = None) -> None:
        from services.perception.lights import model as light_model

        self.config = config
        self.poses = poses if poses is not None else EgoPoses(config.pose_source)
        self.model = light_model.load(Path(config.lights_weights) if config.lights_weights else light_model.WEIGHTS)
        self.roadmap = None
        self.recognizer = None
        self.route: Route | None = None  # the recogniser's
        self._route: Route | None = None  # the newest on the bus
        self._route_new = False
        self.stats = {
            "images": 0,
            "published": 0,
            "dropped": 0,
            "bad_images": 0,
            "no_pose": 0,
            "no_route": 0,
            "failed": 0,
            "routes": 0,
        }
        self.latencies: deque[float] = deque(maxlen=2000)
        self.inbox = _Newest(threading.Condition(), self.stats, "images")

    def start(self, roadmap, route: Route) -> None:
        """Build the recogniser for the session's map and route (raises ValueError on a route it cannot use)."""
        self.roadmap = roadmap
        self._build(route)

    def _build(self, route: Route) -> None:
        from services.perception.lights.recognizer import LightRecognizer

        self.recognizer = LightRecognizer(self.roadmap, route, model=self.model)
        self.route = route
        self.stats["routes"] += 1

    def on_route(self, route: Route) -> None:
        """A route on the bus (Zenoh thread: only recorded; the worker rebuilds before its next image)."""
        with self.inbox.cond:
            self._route, self._route_new = route, True

    def on_image(self, image: CameraImage) -> None:
        self.inbox.put(image)

    def _maybe_rebuild(self) -> None:
        with self.inbox.cond:
            route, new = self._route, self._route_new
            self._route_new = False
        if not new or route is None or self.roadmap is None or route == self.route:
            return
        try:
            self._build(route)
            log.info("route changed: %d points, %.0f m: traffic-light recogniser rebuilt", len(route.x), route.length)
        except (ValueError, KeyError) as exc:
            log.warning("route unusable for the traffic-light gate, keeping the previous one: %s", exc)

    def handle(self, image: CameraImage, stopping, received: float | None = None) -> LightObservations:
        """Decode, wait for the image's pose, recognise; `status: "error"` for a bad image or a missing pose."""
        received = time.perf_counter() if received is None else received
        self._maybe_rebuild()
        source = self.poses.current
        try:
            rgb = decode_image(image)
        except ImageError as exc:
            self.stats["bad_images"] += 1
            return light_error(image, "invalid_value", f"image: {exc}", source)
        if self.recognizer is None:
            self.stats["no_route"] += 1
            return light_error(image, "invalid_value", "no map and route yet", source)
        pose, source = self.poses.wait_at(image.stamp, self.config.pose_wait_s, stopping)
        if pose is None:
            self.stats["no_pose"] += 1
            return light_error(image, "invalid_value", f"no ego pose ({source}) at stamp {image.stamp:.3f} s", source)
        try:
            K = np.asarray(image.K, dtype=float).reshape(3, 3)
            out = self.recognizer.observe_rgb(
                rgb,
                K,
                image.extrinsics,
                pose,
                session=image.session,
                tick=image.tick,
                stamp=image.stamp,
                pose_source=source,
            )
        except Exception as exc:
            self.stats["failed"] += 1
            log.exception("tick %d: traffic-light recognition failed", image.tick)
            return light_error(image, "internal_error", f"{type(exc).__name__}: {exc}", source)
        out.latency = time.perf_counter() - received
        self.latencies.append(out.latency)
        return out


def _threads(config: PerceptionConfig) -> None:
    """Process-wide thread pools: one thread by default (measured: torch's default 2-thread pool on our 2 cores
    took the camera path from ~12 ms to 85-155 ms median next to the LiDAR worker and the simulator)."""
    import cv2

    cv2.setNumThreads(config.threads)
    if config.camera:  # (the learned LiDAR detector sets its own torch threads)
        import torch

        torch.set_num_threads(config.threads)


def main(config: PerceptionConfig) -> int:
    """Perceive for `config.session` until SIGTERM / SIGINT; the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    _threads(config)
    poses = EgoPoses(config.pose_source)
    try:  # before connecting: missing or corrupt weights fail here, with the path
        worker = Worker(config, poses) if config.lidar else None
    except ValueError as exc:  # the learned detector's WeightsError is a ValueError
        log.error("LiDAR detector: %s", exc)
        return 1
    try:
        lights = LightWorker(config, poses) if config.camera else None
    except RuntimeError as exc:  # the traffic-light classifier's WeightsError
        log.error("traffic lights: %s", exc)
        return 1
    runtime = bus.ServiceRuntime(
        SERVICE, config.instance, connect=config.connect or None, connect_timeout=config.connect_timeout
    )
    sid = config.session
    with runtime as rt:

        def stopping() -> bool:
            return rt.stopping

        def on_estimate(est) -> None:
            if poses.add_estimate(est.stamp, est.x, est.y, est.yaw, ok=est.status == "ok"):
                log.info("localization estimates arrive: perceiving on the estimated ego pose")

        if config.pose_source != "localization":

            def on_gt(gt: GroundTruth) -> None:
                poses.add_truth(gt.stamp, gt.ego.x, gt.ego.y, gt.ego.yaw)

            rt.subscribe(keys.session_ground_truth(sid), GroundTruth, on_gt)
        if config.pose_source != "ground_truth":
            from schemas.navigation import EgoEstimate

            rt.subscribe(keys.session_ego_estimate(sid), EgoEstimate, on_estimate)
            if config.pose_source == "auto" and bus.alive_instances(rt.session, "localization", timeout=1.0):
                poses.localization_alive()

        threads, subs = [], {}
        if worker is not None:
            det_out = rt.publisher(keys.session_detections(sid), block=True)
            trk_out = rt.publisher(keys.session_tracks(sid), block=True)

            def work_lidar() -> None:
                while not rt.stopping:
                    item = worker.inbox.take(stopping)
                    if item is None:
                        continue
                    dets, tracks = worker.handle(item[0], stopping, received=item[1])
                    det_out.put(dets)
                    trk_out.put(tracks)
                    worker.stats["published"] += 1

            subs["sweeps"] = rt.subscribe(keys.session_lidar(sid), LidarSweep, worker.on_sweep)
            threads.append(threading.Thread(target=work_lidar, name="perception-lidar", daemon=True))
        if lights is not None:
            rt.subscribe(keys.session_route(sid), Route, lights.on_route)
            deadline = time.monotonic() + config.startup_timeout_s
            try:
                roadmap = bus.fetch_road_map(rt, sid, timeout=config.map_timeout_s, deadline=deadline)
                route = bus.fetch_route(rt, sid, timeout=config.map_timeout_s, deadline=deadline)
            except TimeoutError as exc:
                log.error("camera: %s (%g s)", exc, config.startup_timeout_s)
                return 1
            if roadmap is None or route is None:
                return 0  # stopped during start-up
            lights.start(roadmap, route)
            log.info(
                "camera: map with %d signals, route %d points: %d signalised junction entries",
                len(roadmap.signals),
                len(route.x),
                len(lights.recognizer.gate.entries),
            )
            light_out = rt.publisher(keys.session_light_observations(sid), block=True)

            def work_camera() -> None:
                while not rt.stopping:
                    item = lights.inbox.take(stopping)
                    if item is None:
                        continue
                    light_out.put(lights.handle(item[0], stopping, received=item[1]))
                    lights.stats["published"] += 1

            subs["images"] = rt.subscribe(keys.session_camera(sid), CameraImage, lights.on_image)
            threads.append(threading.Thread(target=work_camera, name="perception-camera", daemon=True))
        for thread in threads:
            thread.start()
        log.info(
            "perceiving for session %s (lidar %s, camera %s, pose: %s now %s), alive at %s",
            sid,
            config.lidar,
            config.camera,
            config.pose_source,
            poses.current,
            rt.declare_alive(),
        )

        def report() -> None:
            undecodable = {k: s.decode_errors for k, s in subs.items()}
            if worker is not None:
                log.info("lidar %s, latency %s", worker.stats, latency_stats(worker.latencies))
            if lights is not None:
                log.info("camera %s, latency %s", lights.stats, latency_stats(lights.latencies))
            log.info("pose from %s, undecodable %s", poses.current, undecodable)

        rt.wait(tick=report, every=30.0)
        for thread in threads:
            thread.join(timeout=2.0)
        report()
    return 0
