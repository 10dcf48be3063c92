"""Ego bicycle model and tracking controller: tight tracking of straight and curved trajectories, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.planner import Trajectory
from services.simulator.world.controller import TrackingController
from services.simulator.world.vehicle import Bicycle, VehicleParams

DT = 0.05
P = VehicleParams()


def straight(v: float, T: float = 12.0, y: float = 0.0) -> Trajectory:
    t = np.arange(0.0, T + 1e-9, 0.1)
    n = len(t)
    return Trajectory(
        t=t.tolist(), x=(v * t).tolist(), y=[y] * n, yaw=[0.0] * n, v=[v] * n, a=[0.0] * n, kappa=[0.0] * n
    )


def circle(radius: float, v: float, T: float = 12.0) -> Trajectory:
    """Box-centre trajectory on a circle through the origin, heading +x, turning left."""
    t = np.arange(0.0, T + 1e-9, 0.1)
    th = v * t / radius
    n = len(t)
    return Trajectory(
        t=t.tolist(),
        x=(radius * np.sin(th)).tolist(),
        y=(radius * (1 - np.cos(th))).tolist(),
        yaw=th.tolist(),
        v=[v] * n,
        a=[0.0] * n,
        kappa=[1.0 / radius] * n,
    )


def run(traj: Trajectory | None, car: Bicycle, seconds: float, stamp: float = 0.0, t0: float = 0.0):
    ctl = TrackingController(P)
    ctl.set_trajectory(traj, stamp)
    log = []
    for k in range(round(seconds / DT)):
        now = t0 + k * DT
        steer, accel = ctl.command(car.state, now, DT)
        car.step(steer, accel, DT)
        cx, cy = car.centre
        log.append((now + DT, cx, cy, car.state.yaw, car.state.v, car.state.a, car.state.steer))
    return np.array(log)


def test_tracks_a_straight_trajectory_within_centimetres():
    car = Bicycle.from_centre(P, 0.0, 0.3, 0.0, 10.0)  # starts 0.3 m off the line
    log = run(straight(10.0), car, 10.0)
    settled = log[log[:, 0] >= 2.0]
    assert np.max(np.abs(settled[:, 2])) < 0.02
    assert np.max(np.abs(settled[:, 4] - 10.0)) < 0.02
    # The timed reference: the box centre is where the trajectory says at that time.
    assert abs(settled[-1, 1] - 10.0 * settled[-1, 0]) < 0.3


@pytest.mark.parametrize(("radius", "speed"), [(30.0, 8.0), (15.0, 5.0), (60.0, 12.0)])
def test_tracks_a_curved_trajectory_within_centimetres(radius, speed):
    car = Bicycle.from_centre(P, 0.0, 0.0, 0.0, speed)
    log = run(circle(radius, speed), car, 10.0)
    settled = log[log[:, 0] >= 2.5]
    err = np.abs(np.hypot(settled[:, 1], settled[:, 2] - radius) - radius)
    assert err.max() < 0.05
    assert np.max(np.abs(settled[:, 4] - speed)) < 0.05
    # Body yaw trails the centre's path tangent by the kinematic sideslip, never more.
    assert np.max(np.abs(settled[:, 6] - math.atan(P.wheelbase / math.sqrt(radius**2 - P.rear_to_centre**2)))) < 0.01


def test_follows_speed_changes_with_feed_forward():
    t = np.arange(0.0, 10.0 + 1e-9, 0.1)
    v = np.clip(2.0 + 1.5 * t, 0.0, 12.0)
    x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.1)))
    a = np.gradient(v, 0.1)
    n = len(t)
    traj = Trajectory(
        t=t.tolist(), x=x.tolist(), y=[0.0] * n, yaw=[0.0] * n, v=v.tolist(), a=a.tolist(), kappa=[0.0] * n
    )
    car = Bicycle.from_centre(P, 0.0, 0.0, 0.0, 2.0)
    log = run(traj, car, 9.0)
    ref = np.interp(log[:, 0], t, v)
    assert np.max(np.abs(log[log[:, 0] > 1.0, 4] - ref[log[:, 0] > 1.0])) < 0.25


def test_respects_steering_acceleration_and_jerk_limits():
    # A demand far beyond the car: a 5 m radius at 12 m/s, then a full stop from 12 m/s in 1 s.
    car = Bicycle.from_centre(P, 0.0, 0.0, 0.0, 12.0)
    log = run(circle(5.0, 12.0, T=3.0), car, 3.0)
    steer, acc = log[:, 6], log[:, 5]
    assert np.max(np.abs(steer)) <= P.max_steer + 1e-12
    assert np.max(np.abs(np.diff(np.concatenate(([0.0], steer))))) <= P.max_steer_rate * DT + 1e-12
    t = np.arange(0.0, 2.0 + 1e-9, 0.1)
    v = np.clip(12.0 - 12.0 * t, 0.0, None)
    x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.1)))
    n = len(t)
    stop = Trajectory(
        t=t.tolist(), x=x.tolist(), y=[0.0] * n, yaw=[0.0] * n, v=v.tolist(), a=[-12.0] * n, kappa=[0.0] * n
    )
    car = Bicycle.from_centre(P, 0.0, 0.0, 0.0, 12.0)
    log = run(stop, car, 4.0)
    acc = np.concatenate(([0.0], log[:, 5]))
    assert np.min(acc) >= -P.max_brake - 1e-12
    moving = log[:, 4] > 0
    jerk = np.abs(np.diff(acc))[moving]
    assert np.max(jerk) <= P.max_jerk * DT + 1e-9
    assert log[-1, 4] == 0.0
    assert np.all(log[:, 4] >= 0.0)


def test_no_trajectory_brakes_to_a_stop_and_holds():
    car = Bicycle.from_centre(P, 0.0, 0.0, 0.0, 10.0)
    log = run(None, car, 5.0)
    assert log[-1, 4] == 0.0
    x_stop = log[-1, 1]
    # 10 m/s at 4 m/s^2 (after the jerk-limited onset): about 12.5 m plus the onset.
    assert 12.0 < x_stop < 16.0
    assert np.all(np.diff(log[:, 4]) <= 1e-12)


def test_exhausted_trajectory_brakes_and_stamp_is_respected():
    # A trajectory stamped 1 s ago is read from its t = 1 s sample on, and brakes once used up.
    car = Bicycle.from_centre(P, 10.0, 0.0, 0.0, 10.0)
    log = run(straight(10.0, T=2.0), car, 4.0, stamp=0.0, t0=1.0)
    assert abs(log[10, 1] - 10.0 * log[10, 0]) < 0.3  # on the timed reference at t = 1.5 s
    braking = log[log[:, 0] > 2.3, 4]
    assert np.all(np.diff(braking) <= 0.0) and braking[0] < 10.0  # braking since t = 2 s
    assert log[-1, 4] == 0.0


def test_box_centre_and_rear_axle_agree():
    car = Bicycle.from_centre(P, 5.0, -3.0, 0.7, 4.0)
    cx, cy = car.centre
    assert math.isclose(cx, 5.0, abs_tol=1e-12) and math.isclose(cy, -3.0, abs_tol=1e-12)
    assert math.isclose(math.hypot(cx - car.state.x, cy - car.state.y), P.rear_to_centre)
