"""The localization service over real Zenoh: GNSS / IMU / speedometer in, EgoEstimate out (plain msgpack)."""

from __future__ import annotations

import math
import queue
import time

import msgpack
import pytest

from paas import bus
from paas.launcher import ServiceProcess, paas_command, running_services
from paas.maps.geodesy import GeoReference
from paas.maps.towns import maps_dir, town_path
from schemas import keys
from schemas.navigation import GnssFix, ImuSample, SpeedSample
from schemas.session import MapReply
from services.simulator.sensors.navigation import NavigationSensors, NavigationSpec

SID = "loc-contract"


@pytest.mark.contract
@pytest.mark.timeout(90)
@pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}")
def test_sensor_messages_in_estimates_out_bad_input_counted():
    xodr = town_path("Town01").read_text()
    sensors = NavigationSensors(NavigationSpec(), GeoReference(), seed=5, session=SID)
    x0, y0, yaw, v = 100.0, -50.0, 0.4, 6.0
    with running_services(planners=0) as stack:
        s = stack.session
        map_reply = bus.encode(MapReply(town="Town01", xodr=xodr))
        served = bus.serve(s, keys.session_map(SID), lambda _p: map_reply, lambda e: map_reply)
        got: queue.Queue = queue.Queue()
        sub = s.declare_subscriber(keys.session_ego_estimate(SID), lambda sample: got.put(sample.payload.to_bytes()))
        proc = ServiceProcess(
            "localization",
            paas_command("localization", "--session", SID, "--connect", stack.endpoint, "--instance", "loc-1"),
        )
        pubs = {
            GnssFix: keys.session_gnss(SID),
            ImuSample: keys.session_imu(SID),
            SpeedSample: keys.session_speedometer(SID),
        }
        truth = []
        try:
            stack.watch.wait_for(keys.alive("localization", "loc-1"), timeout=30.0, proc=proc)
            for k in range(60):  # 3 s of a straight drive at 6 m/s
                t = 0.05 * k
                x, y = x0 + v * t * math.cos(yaw), y0 + v * t * math.sin(yaw)
                truth.append((t, x, y))
                for m in sensors.sample(k, t, x, y, yaw, v):
                    bus.publish(s, pubs[type(m)], m, block=True)
                time.sleep(0.004)
            # bad input: a NaN fix, an impossible fix, an undecodable payload, a stale and a duplicate sample
            bus.publish(s, pubs[GnssFix], GnssFix(session=SID, stamp=3.0, latitude=math.nan, longitude=0.0), block=True)
            bus.publish(s, pubs[GnssFix], GnssFix(session=SID, stamp=3.0, latitude=91.0, longitude=0.0), block=True)
            s.put(pubs[GnssFix], b"\x93not a map")
            stale = SpeedSample(session=SID, stamp=0.5, speed=6.0)
            bus.publish(s, pubs[SpeedSample], stale, block=True)
            x, y = truth[-1][1:]
            time.sleep(0.3)  # keys are delivered independently: let the bad input arrive first
            last = sensors.sample(60, 3.0, x + v * 0.05 * math.cos(yaw), y + v * 0.05 * math.sin(yaw), yaw, v)
            for m in last + [last[-1]]:  # the IMU sample of 3.0 s twice
                bus.publish(s, pubs[type(m)], m, block=True)
            time.sleep(0.3)
            x, y = x + v * 0.1 * math.cos(yaw), y + v * 0.1 * math.sin(yaw)
            for m in sensors.sample(61, 3.05, x, y, yaw, v):
                bus.publish(s, pubs[type(m)], m, block=True)
            msgs = []
            deadline = time.monotonic() + 15.0
            while time.monotonic() < deadline:
                try:
                    msgs.append(msgpack.unpackb(got.get(timeout=1.0), raw=False))
                except queue.Empty:
                    if msgs and msgs[-1]["stamp"] >= 3.05 - 1e-9:
                        break
        finally:
            rc = proc.stop()
            log = proc.log_path.read_text(errors="replace")
            proc.cleanup()
            sub.undeclare()
            served.close(undeclare=True)
    assert len(msgs) >= 55, (len(msgs), log[-2000:])
    assert msgs[0]["version"] == 1 and msgs[0]["session"] == SID
    stamps = [m["stamp"] for m in msgs]
    assert stamps == sorted(stamps), "one estimate per IMU sample, in order"
    final = msgs[-1]
    assert final["stamp"] == pytest.approx(3.05) and final["converged"] is True and final["status"] == "ok"
    assert len(final["covariance"]) == 25
    xt, yt = x0 + v * 3.05 * math.cos(yaw), y0 + v * 3.05 * math.sin(yaw)
    assert math.hypot(final["x"] - xt, final["y"] - yt) < 1.0
    assert abs(final["yaw"] - yaw) < math.radians(3.0) and abs(final["v"] - v) < 0.3
    rejected = final["rejected"]
    assert rejected.get("gnss.invalid") == 2 and rejected.get("speed.stale") == 1, rejected
    assert rejected.get("imu.duplicate") == 1, rejected
    assert final["accepted"]["gnss"] >= 25 and final["accepted"]["accel"] >= 55
    assert "undecodable 1" in log, "the garbage payload is counted by the subscriber, the service stays up"
    assert rc == 0
