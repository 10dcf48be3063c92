"""The Kalman tracker: convergence on known motion, crossing targets keep their ids, the track lifecycle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.perception import DetectedObject
from services.perception.tracker import MODELS, Tracker, TrackerConfig

DT = 0.1


def det(x, y, kind="vehicle", yaw=0.0, conf=0.9, L=4.5, W=1.8):
    return DetectedObject(kind=kind, confidence=conf, x=x, y=y, yaw=yaw, length=L, width=W, height=1.5, points=50)


def to_body(x, y, pose):
    ex, ey, eyaw = pose
    c, s = math.cos(eyaw), math.sin(eyaw)
    return c * (x - ex) + s * (y - ey), -s * (x - ex) + c * (y - ey)


def test_constant_velocity_target_converges_in_the_map_frame_while_the_ego_moves():
    rng = np.random.default_rng(0)
    tr = Tracker()
    heading, speed = 0.6, 10.0
    for k in range(40):
        t = k * DT
        gx, gy = 5.0 + speed * math.cos(heading) * t, -3.0 + speed * math.sin(heading) * t
        pose = (2.0 * t, 1.0, 0.3 + 0.01 * k)  # the ego drives and turns: detections are body-frame
        bx, by = to_body(gx + rng.normal(0, 0.2), gy + rng.normal(0, 0.2), pose)
        out = tr.update([det(bx, by, yaw=heading - pose[2] + math.pi)], pose, t)  # box yaw flipped by pi
    [o] = out
    assert o.state == "confirmed" and o.hits == 40
    assert math.hypot(o.x - gx, o.y - gy) < 0.3
    assert o.v == pytest.approx(speed, abs=0.4)
    cov = np.array(o.covariance).reshape(5, 5)
    yaw_err = abs((o.yaw - heading + math.pi) % (2 * math.pi) - math.pi)
    assert yaw_err < 0.1 and yaw_err < 3.0 * math.sqrt(cov[2, 2])  # right way round, and consistent
    assert abs(o.a) < 1.0
    np.testing.assert_allclose(cov, cov.T)
    assert np.linalg.eigvalsh(cov).min() > -1e-9
    meas = MODELS["vehicle"].meas
    assert 0 < cov[0, 0] < meas**2 and 0 < cov[3, 3] < 1.0  # tighter than one measurement; speed known


def test_acceleration_is_estimated_along_the_heading():
    tr = Tracker()
    for k in range(50):
        t = k * DT
        x = 2.0 * t + 0.5 * 2.0 * t * t  # v0 = 2 m/s, a = 2 m/s^2 along +x
        out = tr.update([det(x, 10.0)], (0.0, 0.0, 0.0), t)
    [o] = out
    assert o.a == pytest.approx(2.0, abs=0.3)
    assert o.v == pytest.approx(2.0 + 2.0 * 4.9, abs=0.3)


def test_crossing_pedestrians_keep_their_ids():
    tr = Tracker()
    ids_a, ids_b = set(), set()
    for k in range(60):
        t = k * DT
        # Two pedestrians on an X (crossing headings 0.46 and 2.68 rad): they meet at (10, 0) at t = 3 s.
        a = (7.0 + 1.0 * t, -1.5 + 0.5 * t)
        b = (13.0 - 1.0 * t, -1.5 + 0.5 * t)
        out = tr.update(
            [det(*a, kind="pedestrian", L=0.5, W=0.5), det(*b, kind="pedestrian", L=0.5, W=0.5)], (0.0, 0.0, 0.0), t
        )
        if k >= 3:
            assert len(out) == 2
            if math.hypot(a[0] - b[0], a[1] - b[1]) < 1.0:
                continue  # at the crossing itself either label is right
            for o in out:
                da, db = math.hypot(o.x - a[0], o.y - a[1]), math.hypot(o.x - b[0], o.y - b[1])
                (ids_a if da < db else ids_b).add(o.id)
    assert len(ids_a) == 1 and len(ids_b) == 1 and ids_a != ids_b


def test_birth_confirmation_coasting_and_deletion():
    cfg = TrackerConfig(confirm_hits=3, max_misses=4)
    tr = Tracker(cfg)
    pose = (0.0, 0.0, 0.0)
    assert tr.update([det(10.0, 0.0)], pose, 0.0) == []  # tentative
    assert tr.update([det(10.5, 0.0)], pose, 0.1) == []
    [o] = tr.update([det(11.0, 0.0)], pose, 0.2)
    first = o.id
    states = []
    for k in range(6):  # the object disappears: coast max_misses sweeps, then gone
        out = tr.update([], pose, 0.3 + 0.1 * k)
        states.append(out[0].state if out else None)
    assert states == ["coasting"] * 4 + [None, None]
    # A one-off detection is never output, and ids are never reused.
    assert tr.update([det(30.0, 5.0)], pose, 1.0) == []
    assert tr.update([], pose, 1.1) == [] and tr.update([], pose, 1.2) == []
    for k in range(3):
        out = tr.update([det(11.0, 0.0)], pose, 1.3 + 0.1 * k)
    assert out[0].id != first


def test_gating_by_distance_and_class():
    tr = Tracker()
    pose = (0.0, 0.0, 0.0)
    for k in range(5):
        tr.update([det(10.0, 0.0)], pose, 0.1 * k)
    [track] = [t for t in tr.tracks if t.confirmed]
    # A pedestrian at the car's place does not update the car; a car 10 m away starts its own track.
    tr.update([det(10.0, 0.0, kind="pedestrian", L=0.5, W=0.5), det(20.0, 0.0)], pose, 0.5)
    assert track.misses == 1 and len(tr.tracks) == 3


def test_a_time_jump_resets_and_low_confidence_is_not_born():
    tr = Tracker()
    for k in range(4):
        tr.update([det(10.0, 0.0)], (0.0, 0.0, 0.0), 0.1 * k)
    assert tr.tracks
    tr.update([det(10.0, 0.0, conf=0.1)], (0.0, 0.0, 0.0), 0.05)  # back in time
    assert tr.tracks == []


@pytest.mark.parametrize(("speed", "kind"), [(5.0, "cyclist"), (1.4, "pedestrian")])
def test_a_pedestrian_sized_track_faster_than_people_walk_is_a_cyclist(speed, kind):
    """End-on, a bicycle is detected with a pedestrian's footprint; its speed decides."""
    tr = Tracker()
    for k in range(20):
        t = k * DT
        out = tr.update([det(10.0 + speed * t, 2.0, kind="pedestrian", L=0.6, W=0.6)], (0.0, 0.0, 0.0), t)
    [o] = out
    assert o.kind == kind and o.v == pytest.approx(speed, abs=0.3)
    assert o.length == pytest.approx(1.6 if kind == "cyclist" else 0.6, abs=0.05)
