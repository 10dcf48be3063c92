"""Quintic and quartic polynomials of the Frenet lattice, vectorised over candidates.

Paper section II-A (after Werling et al. 2010): lateral d(t) and the stopping / following /
merging s(t) are quintic, fixing position, velocity and acceleration at 0 and T; velocity
keeping is quartic, leaving the terminal position free. Coefficients are `c[..., 0:6]` of
x(t) = sum c_k t^k, closed form:

    h  = x_T - (x_0 + v_0 T + a_0 T^2 / 2),  h_v = v_T - (v_0 + a_0 T),  h_a = a_T - a_0
    quintic: c3 = (10 h - 4 h_v T + h_a T^2 / 2) / T^3
             c4 = (-15 h + 7 h_v T - h_a T^2) / T^4
             c5 = (6 h - 3 h_v T + h_a T^2 / 2) / T^5
    quartic: c3 = (3 h_v - h_a T) / (3 T^2),  c4 = (h_a T - 2 h_v) / (4 T^3)

Paper eq. (1), the squared-jerk integral, in closed form for x''' = 6 c3 + 24 c4 t + 60 c5 t^2:

    J = 36 c3^2 T + 144 c3 c4 T^2 + (192 c4^2 + 240 c3 c5) T^3 + 720 c4 c5 T^4 + 720 c5^2 T^5
"""

from __future__ import annotations

import numpy as np


def quintic(x0, v0, a0, xT, vT, aT, T) -> np.ndarray:
    """Coefficients (..., 6) of the quintic meeting (x0, v0, a0) at 0 and (xT, vT, aT) at T."""
    x0, v0, a0, xT, vT, aT, T = np.broadcast_arrays(*(np.asarray(q, dtype=float) for q in (x0, v0, a0, xT, vT, aT, T)))
    h = xT - (x0 + v0 * T + 0.5 * a0 * T**2)
    hv = vT - (v0 + a0 * T)
    ha = aT - a0
    c = np.empty(T.shape + (6,))
    c[..., 0], c[..., 1], c[..., 2] = x0, v0, 0.5 * a0
    c[..., 3] = (10.0 * h - 4.0 * hv * T + 0.5 * ha * T**2) / T**3
    c[..., 4] = (-15.0 * h + 7.0 * hv * T - ha * T**2) / T**4
    c[..., 5] = (6.0 * h - 3.0 * hv * T + 0.5 * ha * T**2) / T**5
    return c


def quartic(x0, v0, a0, vT, aT, T) -> np.ndarray:
    """Coefficients (..., 6) (c5 = 0) of the quartic meeting (x0, v0, a0) at 0 and (vT, aT) at T."""
    x0, v0, a0, vT, aT, T = np.broadcast_arrays(*(np.asarray(q, dtype=float) for q in (x0, v0, a0, vT, aT, T)))
    hv = vT - (v0 + a0 * T)
    ha = aT - a0
    c = np.zeros(T.shape + (6,))
    c[..., 0], c[..., 1], c[..., 2] = x0, v0, 0.5 * a0
    c[..., 3] = (3.0 * hv - ha * T) / (3.0 * T**2)
    c[..., 4] = (ha * T - 2.0 * hv) / (4.0 * T**3)
    return c


def jerk_integral(c: np.ndarray, T) -> np.ndarray:
    """Integral of x'''(t)^2 over [0, T] for coefficients c (..., 6) (paper eq. 1)."""
    T = np.asarray(T, dtype=float)
    c3, c4, c5 = c[..., 3], c[..., 4], c[..., 5]
    return (
        36.0 * c3**2 * T
        + 144.0 * c3 * c4 * T**2
        + (192.0 * c4**2 + 240.0 * c3 * c5) * T**3
        + 720.0 * c4 * c5 * T**4
        + 720.0 * c5**2 * T**5
    )


def evaluate(c: np.ndarray, T, t: np.ndarray):
    """Position, velocity, acceleration and jerk of polynomials c (P, 6) on a time grid t (K,).

    Past each polynomial's own T the motion is extended at constant velocity: x(T) + x'(T)(t - T),
    acceleration and jerk zero (the paper's common-horizon extension). Returns four (P, K) arrays.
    """
    T = np.asarray(T, dtype=float)[:, None]
    tt = np.minimum(t[None, :], T)
    tail = np.maximum(t[None, :] - T, 0.0)
    c0, c1, c2, c3, c4, c5 = (c[:, k, None] for k in range(6))
    pos = c0 + tt * (c1 + tt * (c2 + tt * (c3 + tt * (c4 + tt * c5))))
    vel = c1 + tt * (2.0 * c2 + tt * (3.0 * c3 + tt * (4.0 * c4 + tt * 5.0 * c5)))
    acc = 2.0 * c2 + tt * (6.0 * c3 + tt * (12.0 * c4 + tt * 20.0 * c5))
    jerk = 6.0 * c3 + tt * (24.0 * c4 + tt * 60.0 * c5)
    beyond = tail > 0.0
    pos = pos + vel * tail
    acc = np.where(beyond, 0.0, acc)
    jerk = np.where(beyond, 0.0, jerk)
    return pos, vel, acc, jerk
