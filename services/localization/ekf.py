"""The extended Kalman filter of the ego state (paper §III-B), on filterpy's ExtendedKalmanFilter.

State X = [x, y, θ, v, a, b_g, k_s]: box-centre position (m), body yaw (rad), rear-axle speed (m/s),
longitudinal acceleration (m/s²), gyroscope z bias (rad/s) and speedometer scale error (–); the
first five are the paper's X̂ = [x, y, θ, v, a].

Prediction (driven by each IMU sample: the gyro is the control input, ω = ω_m - b_g) integrates the
kinematic bicycle's box centre, which lies r = ``rear_to_centre`` ahead of the rear axle, at the
interval's mid-point (θ_m = θ + ω dt/2, v_m = v + a dt/2)::

    x' = x + dt (v_m cos θ_m - r ω sin θ_m)      θ' = θ + ω dt     a' = a     (random walk, jerk)
    y' = y + dt (v_m sin θ_m + r ω cos θ_m)      v' = v + a dt     b_g', k_s' (random walks)

(v_m ≥ 0; braking harder than STOP_DECEL through v = 0 ends in a standstill, v' = a' = 0: the car
does not reverse, and a standing car's accelerometer reads no deceleration.)

with F its Jacobian and Q = G σ_ω² Gᵀ (gyro noise through G = ∂X'/∂ω) + random-walk terms.
Measurements (h, all linearised exactly): GNSS (x, y) after the inverse geodetic conversion;
compass π/2 - θ (CARLA: 0 = north, clockwise), residual wrapped to (-π, π]; accelerometer x
``a - r ω²`` (specific force at the centre); speedometer ``v (1 + k_s)``.  Every update is gated on
its Mahalanobis distance yᵀS⁻¹y against the χ² quantile of its dimension before filterpy applies
it (Joseph-form covariance update).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

N_STATE = 7
STOP_DECEL = 0.5  # m/s^2: a deceleration that crosses v = 0 within a step is a stop
IX, IY, ITH, IV, IA, IBG, IKS = range(N_STATE)


@dataclass(frozen=True)
class Noise:
    """Measurement and process noise (1-σ, SI). Defaults match the simulator's default sensors."""

    gnss_m: float = 1.0
    compass_rad: float = math.radians(2.0)
    accel: float = 0.1
    gyro: float = 0.01
    speed: float = 0.1
    jerk: float = 2.0  # m/s^3 per sqrt(s): how fast the acceleration may change
    speed_walk: float = 0.01  # m/s per sqrt(s): model error on v
    position_walk: float = 0.01  # m per sqrt(s): model error on the position
    gyro_bias_walk: float = 2e-4  # rad/s per sqrt(s)
    scale_walk: float = 1e-4  # per sqrt(s)
    rear_to_centre: float = 1.45  # m


def wrap_pi(a):
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


class KinematicEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the nonlinear kinematic prediction above (``set_input`` then ``predict_dt``)."""

    def __init__(self, noise: Noise) -> None:
        super().__init__(dim_x=N_STATE, dim_z=2)
        self.noise = noise
        self.omega_m = 0.0  # gyro z of the current interval, rad/s (bias not removed)
        self._dt = 0.0

    def omega(self) -> float:
        return float(self.omega_m - self.x[IBG, 0])

    def predict_x(self, u=0):
        dt, r = self._dt, self.noise.rear_to_centre
        x = self.x[:, 0]
        w = self.omega_m - x[IBG]
        th_m = x[ITH] + 0.5 * w * dt
        v_m = max(x[IV] + 0.5 * x[IA] * dt, 0.0)  # the car never reverses
        c, s = math.cos(th_m), math.sin(th_m)
        x[IX] += dt * (v_m * c - r * w * s)
        x[IY] += dt * (v_m * s + r * w * c)
        x[ITH] = math.remainder(x[ITH] + w * dt, 2.0 * math.pi)
        v1 = x[IV] + x[IA] * dt
        if v1 < 0.0 and x[IA] < -STOP_DECEL:
            # braking through zero: the car stops within the step and stands (a = 0), it never reverses
            x[IV], x[IA] = 0.0, 0.0
        else:
            x[IV] = v1

    def predict_dt(self, dt: float) -> None:
        """Propagate the state and covariance by `dt` seconds with the current gyro input."""
        if dt <= 0.0:
            return
        nz, r = self.noise, self.noise.rear_to_centre
        x = self.x[:, 0]
        w = self.omega_m - x[IBG]
        th_m = x[ITH] + 0.5 * w * dt
        v_m = x[IV] + 0.5 * x[IA] * dt
        c, s = math.cos(th_m), math.sin(th_m)
        F = np.eye(N_STATE)
        F[IX, ITH] = dt * (-v_m * s - r * w * c)
        F[IY, ITH] = dt * (v_m * c - r * w * s)
        F[IX, IV], F[IY, IV] = dt * c, dt * s
        F[IX, IA], F[IY, IA] = 0.5 * dt * dt * c, 0.5 * dt * dt * s
        F[IV, IA] = dt
        # d/d omega of (x', y', θ'): the gyro enters like -b_g
        gx = dt * (-(v_m * s + r * w * c) * 0.5 * dt - r * s)
        gy = dt * ((v_m * c - r * w * s) * 0.5 * dt + r * c)
        F[IX, IBG], F[IY, IBG], F[ITH, IBG] = -gx, -gy, -dt
        G = np.zeros(N_STATE)
        G[IX], G[IY], G[ITH] = gx, gy, dt
        Q = np.outer(G, G) * nz.gyro**2
        Q[IX, IX] += nz.position_walk**2 * dt
        Q[IY, IY] += nz.position_walk**2 * dt
        # white jerk on a: integrated into v (continuous-time discretisation)
        qj = nz.jerk**2
        Q[IA, IA] += qj * dt
        Q[IV, IA] += qj * dt * dt / 2.0
        Q[IA, IV] += qj * dt * dt / 2.0
        Q[IV, IV] += qj * dt**3 / 3.0 + nz.speed_walk**2 * dt
        Q[IBG, IBG] += nz.gyro_bias_walk**2 * dt
        Q[IKS, IKS] += nz.scale_walk**2 * dt
        self.F, self.Q, self._dt = F, Q, dt
        self.predict()

    # -- measurement models -------------------------------------------------------------------
    def innovation(self, kind: str, z: np.ndarray):
        """(y, H, R, h) of one measurement against the current state."""
        x, nz = self.x[:, 0], self.noise
        H = np.zeros((2 if kind == "gnss" else 1, N_STATE))
        if kind == "gnss":
            H[0, IX] = H[1, IY] = 1.0
            h = np.array([x[IX], x[IY]])
            R = np.eye(2) * nz.gnss_m**2
            y = z - h
        elif kind == "compass":
            H[0, ITH] = -1.0
            h = np.array([0.5 * math.pi - x[ITH]])
            R = np.array([[nz.compass_rad**2]])
            y = wrap_pi(z - h)
        elif kind == "accel":
            H[0, IA] = 1.0
            w = self.omega()
            h = np.array([x[IA] - nz.rear_to_centre * w * w])
            R = np.array([[nz.accel**2]])
            y = z - h
        elif kind == "speed":
            H[0, IV] = 1.0 + x[IKS]
            H[0, IKS] = x[IV]
            h = np.array([x[IV] * (1.0 + x[IKS])])
            R = np.array([[nz.speed**2]])
            y = z - h
        else:
            raise ValueError(kind)
        return y, H, R, h

    def gated_update(self, kind: str, z: np.ndarray, gate: float) -> tuple[bool, float]:
        """Apply the measurement unless its squared Mahalanobis distance exceeds `gate`; (applied, d²)."""
        y, H, R, h = self.innovation(kind, z)
        S = H @ self.P @ H.T + R
        d2 = float(y @ np.linalg.solve(S, y))
        if not math.isfinite(d2) or d2 > gate:
            return False, d2
        self.dim_z = len(y)
        # filterpy's update; the residual callback returns our (wrapped) innovation
        self.update(
            z.reshape(-1, 1), lambda _x: H, lambda _x: h.reshape(-1, 1), R=R, residual=lambda _a, _b: y.reshape(-1, 1)
        )
        if kind == "compass" or kind == "gnss":
            self.x[ITH, 0] = math.remainder(self.x[ITH, 0], 2.0 * math.pi)
        return True, d2
