"""The perception service over real Zenoh: LiDAR sweeps and ground truth in, detections and tracks out."""

from __future__ import annotations

import base64
import json
import math
import queue

import jsonschema
import msgpack
import msgspec
import numpy as np
import pytest

from paas import bus
from paas.launcher import ServiceProcess, paas_command, running_services
from schemas import jsonschema_export, keys
from schemas.session import EgoTruth, GroundTruth
from services.simulator.sensors.lidar import Boxes, Lidar, LidarConfig

SID = "perc-contract"


def _validate(name, wire):
    def json_form(obj):
        if isinstance(obj, bytes):
            return base64.b64encode(obj).decode()
        if isinstance(obj, dict):
            return {k: json_form(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return [json_form(v) for v in obj]
        return obj

    schema = json.loads((jsonschema_export.OUT_DIR / f"{name}.json").read_text())
    jsonschema.Draft202012Validator(schema).validate(json_form(wire))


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
            paas_command("perception", "--session", SID, "--connect", stack.endpoint, "--instance", "perc-1"),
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
                    _validate("session_tracks", err)
                    assert err["status"] == "error" and err["error"]["code"] == "invalid_value"
                    assert msgpack.unpackb(dets.get(timeout=15.0), raw=False)["status"] == "error"
                    sess.put(keys.session_lidar(SID), b"\xc1garbage")
                bus.publish(sess, keys.session_lidar(SID), sweep, block=True)
                last = msgpack.unpackb(tracks.get(timeout=15.0), raw=False)
                d = msgpack.unpackb(dets.get(timeout=15.0), raw=False)
                assert last["status"] == "ok" and last["tick"] == 2 * k, "the service kept running"
            _validate("session_tracks", last)
            _validate("session_detections", d)
            _validate("session_lidar", msgpack.unpackb(bus.encode(sweep), raw=False))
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
