"""The perception core over wire messages: sweep bytes in, schema-valid detections and tracks out."""

from __future__ import annotations

import math

import msgpack
import msgspec
import numpy as np
import pytest

from schemas.perception import LidarSweep, PointsError
from services.perception.pipeline import Perception
from services.simulator.sensors.lidar import Boxes, Lidar, LidarConfig
from tests.support.json_schema import validate_wire


def test_a_moving_car_is_tracked_through_the_wire_format():
    lidar = Lidar(LidarConfig(), seed=0)
    perception = Perception()
    ego = (100.0, 50.0, 0.5)
    for k in range(15):
        t = 0.1 * (k + 1)
        # A car 15 m ahead of the (parked) ego, driving across its view at 5 m/s.
        c, s = math.cos(ego[2]), math.sin(ego[2])
        bx, by = 15.0, -6.0 + 5.0 * t
        car = (ego[0] + c * bx - s * by, ego[1] + s * bx + c * by, ego[2] + math.pi / 2)
        boxes = Boxes(
            *(np.array([v]) for v in (*car, 4.5, 1.8, 1.5)), label=np.array([0]), reflectivity=np.array([0.7])
        )
        sweep = lidar.sweep_message(lidar.scan(ego, boxes), session="s1", tick=2 * (k + 1), stamp_end=round(t, 9))
        wire = msgspec.msgpack.encode(sweep)
        validate_wire("session_lidar", msgpack.unpackb(wire, raw=False))
        dets, tracks = perception.process(msgspec.msgpack.decode(wire, type=LidarSweep), ego)
    validate_wire("session_detections", msgpack.unpackb(msgspec.msgpack.encode(dets), raw=False))
    validate_wire("session_tracks", msgpack.unpackb(msgspec.msgpack.encode(tracks), raw=False))
    [o] = tracks.objects
    assert o.kind == "vehicle" and tracks.frame == "map" and tracks.stamp == pytest.approx(1.5)
    assert math.hypot(o.x - car[0], o.y - car[1]) < 0.5
    assert o.v == pytest.approx(5.0, abs=0.5)
    assert abs((o.yaw - car[2] + math.pi) % (2 * math.pi) - math.pi) < 0.15
    assert perception.timing.total > 0 and tracks.latency >= dets.latency


def test_bad_sweeps_raise_and_leave_the_tracks_alone():
    perception = Perception()
    lidar = Lidar(LidarConfig(), seed=0)
    good = lidar.sweep_message(lidar.scan((0.0, 0.0, 0.0), Boxes.empty()), session="s1", tick=2, stamp_end=0.1)
    perception.process(good, (0.0, 0.0, 0.0))
    stamp = perception.tracker.stamp
    for bad in (
        msgspec.structs.replace(good, count=good.count + 1),
        msgspec.structs.replace(good, points=b"\x00" * 7, count=1),
        msgspec.structs.replace(good, extrinsics=msgspec.structs.replace(good.extrinsics, pitch=0.1)),
    ):
        with pytest.raises(PointsError):
            perception.process(msgspec.structs.replace(bad, stamp_end=0.2), (0.0, 0.0, 0.0))
    assert perception.tracker.stamp == stamp and perception.sweeps == 1
