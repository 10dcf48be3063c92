"""The ego's low-level control: follows the agent's latest timed trajectory like a drive-by-wire stack.

Lateral: pure pursuit on the rear axle.  The trajectory's box-centre samples are moved to the rear
axle (behind the centre along the body yaw, which trails the path tangent by the kinematic sideslip), the closest point of that path is found, and the wheel angle steers onto the point ``Ld``
metres further along it (``Ld = lookahead_min + lookahead_gain * v``, capped; past the path's end the
last heading is extended).  Pure pursuit is exact on a circle, so curves are followed without the
corner cutting of a time-based reference.

Longitudinal: PID on speed with the trajectory's acceleration as feed-forward, plus a small term on
the along-path position error (the sample timed "now" versus where the car is), so the car neither
drifts ahead nor lags behind the timed plan.  References are read at ``now - stamp`` (the
trajectory's ``t`` is relative to the command's stamp).  With no trajectory, or once it is used up,
the car brakes to a stop at ``stop_decel`` and holds the wheel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from schemas.planner import Trajectory
from services.simulator.world.vehicle import BicycleState, VehicleParams


@dataclass(frozen=True)
class ControllerParams:
    """Gains and limits of the tracking controller."""

    lookahead_min: float = 2.5
    lookahead_gain: float = 0.35
    lookahead_max: float = 20.0
    kp: float = 1.2
    ki: float = 0.3
    kd: float = 0.0
    ks: float = 0.4
    integral_limit: float = 3.0
    position_error_limit: float = 2.0
    stop_decel: float = 4.0
    hold_speed: float = 0.05


class _Path:
    """A trajectory on the rear axle: timed samples plus arc length."""

    def __init__(self, traj: Trajectory, stamp: float, rear_to_centre: float) -> None:
        t = np.asarray(traj.t, dtype=float)
        yaw = np.asarray(traj.yaw, dtype=float)
        kappa = np.asarray(traj.kappa, dtype=float) if len(traj.kappa) == len(t) else np.zeros(len(t))
        # The box centre moves along the path tangent; the body (and rear axle) yaw trails it by the
        # kinematic sideslip asin(r * kappa), so the rear axle runs on radius sqrt(R^2 - r^2).
        body = yaw - np.arcsin(np.clip(rear_to_centre * kappa, -0.9, 0.9))
        self.stamp = stamp
        self.t = t
        self.x = np.asarray(traj.x, dtype=float) - rear_to_centre * np.cos(body)
        self.y = np.asarray(traj.y, dtype=float) - rear_to_centre * np.sin(body)
        self.yaw = body
        self.v = np.asarray(traj.v, dtype=float)
        self.a = np.asarray(traj.a, dtype=float)
        self.s = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(self.x), np.diff(self.y)))))

    def closest(self, x: float, y: float) -> float:
        """Arc length of the point of the path closest to (x, y)."""
        if len(self.x) < 2:
            return 0.0
        dx, dy = np.diff(self.x), np.diff(self.y)
        seg2 = dx * dx + dy * dy
        f = np.clip(((x - self.x[:-1]) * dx + (y - self.y[:-1]) * dy) / np.where(seg2 > 0, seg2, 1.0), 0.0, 1.0)
        d2 = (self.x[:-1] + f * dx - x) ** 2 + (self.y[:-1] + f * dy - y) ** 2
        i = int(np.argmin(d2))
        return float(self.s[i] + f[i] * math.sqrt(seg2[i]))

    def point_at(self, s: float) -> tuple[float, float]:
        """Path point at arc length s (extended along the last heading past the end)."""
        end = float(self.s[-1])
        if s <= end and end > 0:
            return float(np.interp(s, self.s, self.x)), float(np.interp(s, self.s, self.y))
        h = float(self.yaw[-1])
        extra = s - end
        return float(self.x[-1]) + extra * math.cos(h), float(self.y[-1]) + extra * math.sin(h)


class TrackingController:
    """Pure pursuit + speed PID following the latest trajectory (see module doc)."""

    def __init__(self, vehicle: VehicleParams, params: ControllerParams | None = None) -> None:
        self.vehicle = vehicle
        self.params = params or ControllerParams()
        self.path: _Path | None = None
        self.integral = 0.0
        self.prev_error = 0.0
        self.exhausted = True

    def set_trajectory(self, traj: Trajectory | None, stamp: float) -> None:
        """Follow ``traj`` (times relative to ``stamp``); None or an empty trajectory means: stop."""
        if traj is None or len(traj.t) == 0:
            self.path = None
            return
        self.path = _Path(traj, stamp, self.vehicle.rear_to_centre)

    def command(self, state: BicycleState, now: float, dt: float) -> tuple[float, float]:
        """(front-wheel angle, acceleration) for the step starting at sim time ``now``."""
        p = self.params
        path = self.path
        tau = now - path.stamp if path is not None else math.inf
        if path is None or tau > float(path.t[-1]) + 1e-9:
            self.exhausted = True
            self.integral = 0.0
            return state.steer, -p.stop_decel
        self.exhausted = False
        tau = max(tau, float(path.t[0]))
        v_ref = float(np.interp(tau, path.t, path.v))
        a_ref = float(np.interp(tau, path.t, path.a))
        s_ref = float(np.interp(tau, path.t, path.s))
        s_now = path.closest(state.x, state.y)
        # Lateral: pure pursuit.
        steer = state.steer
        if path.s[-1] > 0.05:
            ld = min(p.lookahead_max, p.lookahead_min + p.lookahead_gain * max(state.v, v_ref))
            tx, ty = path.point_at(s_now + ld)
            dx, dy = tx - state.x, ty - state.y
            dist = math.hypot(dx, dy)
            if dist > 1e-3:
                alpha = math.atan2(dy, dx) - state.yaw
                steer = math.atan2(2.0 * self.vehicle.wheelbase * math.sin(alpha), dist)
        # Longitudinal: PID on speed + feed-forward + along-path position error.
        if v_ref <= p.hold_speed and a_ref <= 0.0 and state.v < 0.5:
            self.integral = 0.0
            return steer, -p.stop_decel
        err = v_ref - state.v
        self.integral = min(p.integral_limit, max(-p.integral_limit, self.integral + err * dt))
        derr = (err - self.prev_error) / dt if dt > 0 else 0.0
        self.prev_error = err
        e_s = min(p.position_error_limit, max(-p.position_error_limit, s_ref - s_now))
        accel = a_ref + p.kp * err + p.ki * self.integral + p.kd * derr + p.ks * e_s
        return steer, accel
