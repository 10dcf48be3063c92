"""The perception service over real Zenoh: LiDAR sweeps and ground truth in, detections and tracks out."""

from __future__ import annotations

import contextlib
import itertools
import math
import queue
import time

import msgpack
import msgspec
import numpy as np
import pytest

from paas import bus
from paas.launcher import ServiceProcess, paas_command, running_services
from schemas import keys
from schemas.session import EgoTruth, GroundTruth
from services.simulator.sensors.lidar import Boxes, Lidar, LidarConfig
from tests.support.json_schema import validate_wire

SID = "perc-contract"


@pytest.mark.contract
@pytest.mark.timeout(90)
def test_sweeps_in_tracks_out_and_bad_sweeps_answered_with_errors():
    lidar = Lidar(LidarConfig(), seed=0)
    ego = (50.0, -20.0, 0.4)
    c, s = math.cos(ego[2]), math.sin(ego[2])
    with running_services(planners=0) as stack:
        sess = stack.session
        tracks: queue.Queue = queue.Queue()
        dets: queue.Queue = queue.Queue()
        sub_t = sess.declare_subscriber(keys.session_tracks(SID), lambda smp: tracks.put(smp.payload.to_bytes()))
        sub_d = sess.declare_subscriber(keys.session_detections(SID), lambda smp: dets.put(smp.payload.to_bytes()))
        proc = ServiceProcess(
            "perception",
            paas_command(
                "perception", "--session", SID, "--connect", stack.endpoint, "--instance", "perc-1", "--no-camera"
            ),
        )
        try:
            stack.watch.wait_for(keys.alive("perception", "perc-1"), timeout=30.0, proc=proc)
            last = None
            for k in range(1, 7):
                t = round(0.1 * k, 9)
                bx, by = 14.0 + 6.0 * t, 3.5  # a car ahead in the next lane, 6 m/s faster than the parked ego
                car = (ego[0] + c * bx - s * by, ego[1] + s * bx + c * by, ego[2])
                gt = GroundTruth(session=SID, tick=2 * k, stamp=t, ego=EgoTruth(x=ego[0], y=ego[1], yaw=ego[2], v=0.0))
                bus.publish(sess, keys.session_ground_truth(SID), gt, block=True)
                boxes = Boxes(
                    *(np.array([v]) for v in (*car, 4.5, 1.8, 1.5)), label=np.array([0]), reflectivity=np.array([0.7])
                )
                sweep = lidar.sweep_message(lidar.scan(ego, boxes), session=SID, tick=2 * k, stamp_end=t)
                if k == 4:  # a corrupt sweep (count does not match the bytes) and one that does not decode at all
                    bus.publish(sess, keys.session_lidar(SID), msgspec.structs.replace(sweep, count=3), block=True)
                    err = msgpack.unpackb(tracks.get(timeout=15.0), raw=False)
                    validate_wire("session_tracks", err)
                    assert err["status"] == "error" and err["error"]["code"] == "invalid_value"
                    assert msgpack.unpackb(dets.get(timeout=15.0), raw=False)["status"] == "error"
                    sess.put(keys.session_lidar(SID), b"\xc1garbage")
                bus.publish(sess, keys.session_lidar(SID), sweep, block=True)
                last = msgpack.unpackb(tracks.get(timeout=15.0), raw=False)
                d = msgpack.unpackb(dets.get(timeout=15.0), raw=False)
                assert last["status"] == "ok" and last["tick"] == 2 * k, "the service kept running"
            validate_wire("session_tracks", last)
            validate_wire("session_detections", d)
            validate_wire("session_lidar", msgpack.unpackb(bus.encode(sweep), raw=False))
        finally:
            proc.stop()
            sub_t.undeclare()
            sub_d.undeclare()
    assert d["frame"] == "body" and [o["kind"] for o in d["objects"]] == ["vehicle"]
    assert last["frame"] == "map" and last["pose_source"] == "ground_truth"
    # Six good sweeps (the corrupt one was rejected, tracks untouched); map frame, moving at about 6 m/s.
    [o] = last["objects"]
    assert o["kind"] == "vehicle" and o["hits"] == 6
    assert math.hypot(o["x"] - car[0], o["y"] - car[1]) < 0.6
    assert o["v"] == pytest.approx(6.0, abs=1.5) and len(o["covariance"]) == 25


@pytest.mark.contract
@pytest.mark.timeout(150)
def test_simulator_lidar_feeds_the_perception_service_in_closed_loop():
    """`paas simulator --lidar` publishes sweeps of its world; `paas perception` tracks its NPCs from them."""
    from schemas.perception import LidarSweep, TrackedObjects, decode_points

    sid = "perc-sim"
    with running_services(planners=1) as stack:
        sess = stack.session
        sweeps: queue.Queue = queue.Queue()
        tracks: queue.Queue = queue.Queue()
        subs = [
            sess.declare_subscriber(keys.session_lidar(sid), lambda smp: sweeps.put(smp.payload.to_bytes())),
            sess.declare_subscriber(keys.session_tracks(sid), lambda smp: tracks.put(smp.payload.to_bytes())),
        ]
        procs = [
            ServiceProcess(
                "perception-sim",
                paas_command(
                    "perception", "--session", sid, "--connect", stack.endpoint, "--instance", "perc-s", "--no-camera"
                ),
            )
        ]
        try:
            stack.watch.wait_for(keys.alive("perception", "perc-s"), timeout=30.0, proc=procs[0])
            procs.append(
                ServiceProcess(
                    "pipeline-sim",
                    paas_command(
                        "pipeline", "--session", sid, "--connect", stack.endpoint, "--ego-source", "ground_truth"
                    ),
                )
            )
            procs.append(
                ServiceProcess(
                    "simulator-lidar",
                    paas_command(
                        "simulator",
                        "--scenario",
                        "scenarios/red_light_queue.yaml",
                        "--session",
                        sid,
                        "--connect",
                        stack.endpoint,
                        "--lidar",
                    ),
                )
            )
            got_sweeps, got_tracks = [], []
            deadline = time.monotonic() + 90.0
            while time.monotonic() < deadline and (len(got_sweeps) < 10 or not any(got_tracks)):
                with contextlib.suppress(queue.Empty):
                    got_sweeps.append(bus.decode(sweeps.get(timeout=0.5), LidarSweep))
                while not tracks.empty():
                    msg = bus.decode(tracks.get(), TrackedObjects)
                    got_tracks.append([o for o in msg.objects if o.kind == "vehicle"])
        finally:
            for p in reversed(procs):
                p.stop()
            for sub in subs:
                sub.undeclare()
    assert len(got_sweeps) >= 10, "the simulator publishes a sweep every 0.1 s of sim time"
    ticks = [s.tick for s in got_sweeps]
    assert all(b - a == 2 for a, b in itertools.pairwise(ticks)), ticks[:12]
    pts = decode_points(got_sweeps[-1])
    assert pts.shape == (got_sweeps[-1].count, 4) and got_sweeps[-1].count > 10_000
    assert any(got_tracks), "the perception service tracks the scenario's vehicles from the simulated sweeps"
