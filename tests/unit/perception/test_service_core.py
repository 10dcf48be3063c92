"""The service's pure parts: the pose buffer, the worker's error answers, the config checks."""

from __future__ import annotations

import math

import msgspec
import pytest

from paas.config import ConfigError, load_config
from services.perception.config import SERVICE, PerceptionConfig
from services.perception.poses import PoseBuffer
from services.perception.service import Worker
from services.simulator.sensors.lidar import Boxes, Lidar, LidarConfig


def test_pose_buffer_exact_interpolated_and_out_of_span():
    b = PoseBuffer(maxlen=3)
    b.add(0.0, 0.0, 0.0, math.pi - 0.1)
    b.add(0.1, 1.0, 2.0, -math.pi + 0.1)  # across the +-pi seam
    assert b.at(0.1) == (1.0, 2.0, -math.pi + 0.1)
    x, y, yaw = b.at(0.05)
    assert (x, y) == pytest.approx((0.5, 1.0)) and abs(abs(yaw) - math.pi) < 1e-9
    assert b.at(0.2) is None and b.at(-0.1) is None
    b.add(0.2, 0, 0, 0)
    b.add(0.3, 0, 0, 0)
    assert len(b) == 3 and b.at(0.0) is None  # the oldest fell out
    b.add(0.0, 5.0, 5.0, 0.0)  # time went back: a new session
    assert len(b) == 1 and b.at(0.0) == (5.0, 5.0, 0.0)
    b.add(0.1, math.nan, 0.0, 0.0)
    assert len(b) == 1


def _sweep(stamp=0.1):
    lidar = Lidar(LidarConfig(), seed=0)
    boxes = Boxes(
        *(__import__("numpy").array([v]) for v in (12.0, 0.0, 0.0, 4.5, 1.8, 1.5)),
        label=__import__("numpy").array([0]),
        reflectivity=__import__("numpy").array([0.7]),
    )
    return lidar.sweep_message(lidar.scan((0.0, 0.0, 0.0), boxes), session="s1", tick=2, stamp_end=stamp)


def test_worker_answers_errors_for_bad_points_and_missing_poses():
    w = Worker(PerceptionConfig(session="s1", pose_wait_s=0.05))
    never = lambda: False  # noqa: E731
    sweep = _sweep()
    dets, tracks = w.handle(sweep, never)
    assert tracks.status == "error" and tracks.error.code == "invalid_value" and "pose" in tracks.error.message
    w.on_pose(0.1, 0.0, 0.0, 0.0)
    dets, tracks = w.handle(sweep, never)
    assert dets.status == "ok" and [o.kind for o in dets.objects] == ["vehicle"]
    bad = msgspec.structs.replace(sweep, count=sweep.count - 1)
    dets, tracks = w.handle(bad, never)
    assert dets.status == tracks.status == "error" and "points" in dets.error.message
    assert w.stats["no_pose"] == 1 and w.stats["bad_points"] == 1


def test_worker_keeps_only_the_newest_sweep():
    w = Worker(PerceptionConfig(session="s1"))
    w.on_sweep(_sweep(0.1))
    w.on_sweep(_sweep(0.2))
    assert w.next_sweep(lambda: False).stamp_end == 0.2 and w.stats["dropped"] == 1


def test_config_rejects_an_unknown_pose_source():
    with pytest.raises(ConfigError, match="pose_source"):
        load_config(PerceptionConfig, SERVICE, env={}, overrides={"session": "s1", "pose_source": "magic"})
    assert load_config(PerceptionConfig, SERVICE, env={}, overrides={"session": "s1"}).pose_source == "auto"
