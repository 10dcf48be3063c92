"""The perception core: one LiDAR sweep and the ego pose in, detections and tracked objects out.

:class:`Perception` is what the service adapter calls per `LidarSweep` (and what the benchmark runs in
process): it validates and decodes the points (:func:`schemas.perception.decode_points`; a bad sweep
raises :class:`~schemas.perception.PointsError` and leaves the tracker untouched), runs the classical
detector in the body frame and the tracker in the map frame with the given ego pose, and times both.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from schemas.perception import Detections, LidarSweep, PointsError, PoseSource, TrackedObjects, decode_points
from services.perception.detector import DEFAULT_DETECTOR, DetectorConfig, detect
from services.perception.tracker import Tracker, TrackerConfig


@dataclass
class Timing:
    """Wall time of the stages of the last sweep, s."""

    decode: float = 0.0
    detect: float = 0.0
    track: float = 0.0

    @property
    def total(self) -> float:
        return self.decode + self.detect + self.track


class Perception:
    """Detector + tracker over a stream of sweeps of one session."""

    def __init__(self, detector: DetectorConfig | None = None, tracker: TrackerConfig | None = None) -> None:
        self.detector = detector or DetectorConfig(kind=DEFAULT_DETECTOR)
        self.detector.validate()
        self.tracker = Tracker(tracker)
        self.timing = Timing()
        self.sweeps = 0

    def process(
        self,
        sweep: LidarSweep,
        pose: tuple[float, float, float],
        *,
        pose_source: PoseSource = "ground_truth",
    ) -> tuple[Detections, TrackedObjects]:
        """Detections (body frame) and tracks (map frame, through `pose` = ego (x, y, yaw)) of one sweep."""
        t0 = time.perf_counter()
        points = decode_points(sweep)
        m = sweep.extrinsics
        if m.roll != 0.0 or m.pitch != 0.0:
            raise PointsError("extrinsics with roll or pitch are not supported (level LiDAR only)")
        t1 = time.perf_counter()
        v_res = (sweep.upper_fov - sweep.lower_fov) / max(sweep.channels - 1, 1)
        objects = detect(points, m, self.detector, vertical_resolution=v_res)
        t2 = time.perf_counter()
        tracks = self.tracker.update(objects, pose, sweep.stamp_end)
        t3 = time.perf_counter()
        self.timing = Timing(decode=t1 - t0, detect=t2 - t1, track=t3 - t2)
        self.sweeps += 1
        dets = Detections(
            session=sweep.session, tick=sweep.tick, stamp=sweep.stamp_end, objects=objects, latency=t2 - t0
        )
        out = TrackedObjects(
            session=sweep.session,
            tick=sweep.tick,
            stamp=sweep.stamp_end,
            pose_source=pose_source,
            objects=tracks,
            latency=t3 - t0,
        )
        return dets, out
