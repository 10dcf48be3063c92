"""The ego vehicle: a kinematic bicycle with actuator limits.

State lives on the rear axle internally (where the kinematic bicycle is exact) and is reported on the
box centre as the wire uses (schemas/FRAMES.md): centre = rear axle + ``rear_to_centre`` along yaw.
Inputs are a front-wheel angle and a longitudinal acceleration command; the actuators follow them
within limits: steering angle and steering rate, acceleration/braking and jerk.  The speed never goes
negative (no reversing).  Each step integrates the arc exactly for the step's mean speed and
curvature, so straight and constant-curvature motion is free of integration drift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class VehicleParams:
    """Geometry and actuator limits of the ego (a mid-size car like CARLA's default Lincoln MKZ)."""

    length: float = 4.5
    width: float = 1.8
    wheelbase: float = 2.9
    rear_to_centre: float = 1.45
    max_steer: float = (
        0.7  # rad: curvature tan(0.7)/2.9 = 0.29 1/m, above the planner limit use of CARLA junctions (0.26)
    )
    max_steer_rate: float = 1.0
    max_accel: float = 3.5
    max_brake: float = 8.0
    max_jerk: float = 15.0
    max_speed: float = 40.0


@dataclass
class BicycleState:
    """Rear-axle state: position, yaw, speed, acceleration and front-wheel angle (SI units)."""

    x: float
    y: float
    yaw: float
    v: float = 0.0
    a: float = 0.0
    steer: float = 0.0


class Bicycle:
    """Kinematic bicycle: ``step(steer_cmd, accel_cmd, dt)`` advances the state within the limits."""

    def __init__(self, params: VehicleParams, state: BicycleState) -> None:
        self.params = params
        self.state = state
        self.distance = 0.0

    @classmethod
    def from_centre(cls, params: VehicleParams, x: float, y: float, yaw: float, v: float = 0.0) -> Bicycle:
        """A bicycle whose box centre is at (x, y) with the given yaw and speed."""
        r = params.rear_to_centre
        return cls(params, BicycleState(x - r * math.cos(yaw), y - r * math.sin(yaw), yaw, max(0.0, v)))

    @property
    def centre(self) -> tuple[float, float]:
        """Box centre in the map frame."""
        s, r = self.state, self.params.rear_to_centre
        return s.x + r * math.cos(s.yaw), s.y + r * math.sin(s.yaw)

    @property
    def kappa(self) -> float:
        """Path curvature of the rear axle, 1/m."""
        return math.tan(self.state.steer) / self.params.wheelbase

    def step(self, steer_cmd: float, accel_cmd: float, dt: float) -> None:
        """Advance by ``dt`` seconds towards the commanded wheel angle and acceleration."""
        p, s = self.params, self.state
        # Steering: angle and rate limits.
        target = min(p.max_steer, max(-p.max_steer, steer_cmd))
        dmax = p.max_steer_rate * dt
        steer0 = s.steer
        s.steer = steer0 + min(dmax, max(-dmax, target - steer0))
        # Longitudinal: acceleration/brake and jerk limits.
        a_target = min(p.max_accel, max(-p.max_brake, accel_cmd))
        jmax = p.max_jerk * dt
        a = s.a + min(jmax, max(-jmax, a_target - s.a))
        v0 = s.v
        v1 = min(p.max_speed, v0 + a * dt)
        if v1 <= 0.0:
            # Stops within the step: travel v0^2 / (2 |a|) and hold; a standing car reports a = 0.
            travel = 0.5 * v0 * v0 / -a if a < 0 and v0 > 0 else 0.0
            travel = min(travel, v0 * dt)
            v1 = 0.0
            a = 0.0 if v0 <= 0.0 else a
        else:
            travel = 0.5 * (v0 + v1) * dt
        kappa = math.tan(0.5 * (steer0 + s.steer)) / p.wheelbase
        dyaw = kappa * travel
        if abs(dyaw) < 1e-9:
            mid = s.yaw + 0.5 * dyaw
            s.x += travel * math.cos(mid)
            s.y += travel * math.sin(mid)
        else:
            radius = 1.0 / kappa
            s.x += radius * (math.sin(s.yaw + dyaw) - math.sin(s.yaw))
            s.y -= radius * (math.cos(s.yaw + dyaw) - math.cos(s.yaw))
        s.yaw = math.atan2(math.sin(s.yaw + dyaw), math.cos(s.yaw + dyaw))
        s.v = v1
        s.a = a if v1 > 0.0 or v0 > 0.0 else 0.0
        self.distance += travel
