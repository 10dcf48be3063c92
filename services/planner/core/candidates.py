"""Candidate trajectories of the lattice in Cartesian form, from longitudinal x lateral profile pairs.

Every candidate pairs one longitudinal profile s(t) (row `cl` of the (P, K) profile arrays) with
one lateral profile d(t) (row `cq` of the (Q, K) arrays); P and Q are much smaller than the number
of candidates N (the standard scene: 108 and 42 against 540). The reference-line lookups at s and
every product of them with s-terms alone are evaluated once per longitudinal profile; only the
terms that mix s and d are evaluated per candidate (N, K). The formulas are those of
ReferenceLine.to_cartesian (Werling et al., ICRA 2010), with the same operations in the same order,
so each number equals what converting the candidate on its own gives:

    x = r_x - d sin h,   y = r_y + d cos h
    v_t = s' (1 - k d),  v_n = d'
    a_t = s'' (1 - k d) - s' (k_s s' d + 2 k d'),   a_n = d'' + k s'^2 (1 - k d)
    v = |(v_t, v_n)|,  a = (v_t a_t + v_n a_n) / v,  kappa = (v_t a_n - v_n a_t) / v^3,
    heading = h + atan2(v_n, v_t)

(h, k, k_s: the line's heading, curvature and dk/ds at s). Headings are computed only for the rows
that need them (`heading`): the collision check uses cos/sin of the heading, which follow from
v_t / v and v_n / v without trigonometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.planner.core.reference_line import STANDSTILL_SPEED


@dataclass
class Candidates:
    """(N, K) Cartesian states of N candidates; `cl`, `cq` their longitudinal and lateral profile rows."""

    cl: np.ndarray
    cq: np.ndarray
    x: np.ndarray
    y: np.ndarray
    v: np.ndarray
    a: np.ndarray
    kappa: np.ndarray
    d: np.ndarray
    cos_rel: np.ndarray  # cos, sin of the heading relative to the reference line
    sin_rel: np.ndarray
    cos_h: np.ndarray  # cos, sin of the reference line's heading at the candidate's s
    sin_h: np.ndarray
    moving: np.ndarray  # v > STANDSTILL_SPEED
    _rh: np.ndarray  # (P, K) reference heading per longitudinal profile
    _parts: tuple  # v_t, v_n, a_t, a_n

    def heading(self, rows) -> np.ndarray:
        """Heading (rows, K) of the direction of motion; at standstill the direction it starts to move in, else
        the line's (as ReferenceLine.to_cartesian)."""
        vt, vn, at, an = (q[rows] for q in self._parts)
        moving = self.moving[rows]
        rel = np.where(moving, np.arctan2(vn, vt), np.where(at > 1e-9, np.arctan2(an, at), 0.0))
        return self._rh[self.cl[rows]] + rel


def combine(frame, sd, sdd, d_q, dd_q, ddd_q, cl, cq, *, lateral_per_candidate: bool = False) -> Candidates:
    """Candidates from the reference frame at the longitudinal profiles (ReferenceLine.sample_frame of s, each
    (P, K)), s' and s'' (P, K), the lateral profiles d, d', d'' (Q, K) and the row indices cl, cq (N,).
    `lateral_per_candidate`: the lateral arrays are already one row per candidate (cq = 0..N-1; low speed)."""
    rx, ry, rh, cos_p, sin_p, rk, rdk = frame
    # Longitudinal-only factors, once per profile (the left-to-right products of the formulas above).
    rdk_sd = rdk * sd
    rk2 = 2.0 * rk
    rk_sd_sd = rk * sd * sd
    d, dd, ddd = (d_q, dd_q, ddd_q) if lateral_per_candidate else (d_q[cq], dd_q[cq], ddd_q[cq])
    cos_h, sin_h, k = cos_p[cl], sin_p[cl], rk[cl]
    s_dot = sd[cl]
    x = rx[cl] - d * sin_h
    y = ry[cl] + d * cos_h
    one_kd = 1.0 - k * d
    vt = s_dot * one_kd
    vn = dd
    at = sdd[cl] * one_kd - s_dot * (rdk_sd[cl] * d + rk2[cl] * dd)
    an = ddd + rk_sd_sd[cl] * one_kd
    v = np.sqrt(vt * vt + vn * vn)
    moving = v > STANDSTILL_SPEED
    if moving.all():
        a = (vt * at + vn * an) / v
        kappa = (vt * an - vn * at) / v**3
        cos_rel, sin_rel = vt / v, vn / v
    else:
        v_safe = np.where(moving, v, 1.0)
        a = np.where(moving, (vt * at + vn * an) / v_safe, at)
        kappa = np.where(moving, (vt * an - vn * at) / v_safe**3, k / np.where(np.abs(one_kd) > 1e-9, one_kd, 1.0))
        cos_rel = np.where(moving, vt / v_safe, 1.0)
        sin_rel = np.where(moving, vn / v_safe, 0.0)
    return Candidates(
        cl=cl,
        cq=cq,
        x=x,
        y=y,
        v=v,
        a=a,
        kappa=kappa,
        d=d,
        cos_rel=cos_rel,
        sin_rel=sin_rel,
        cos_h=cos_h,
        sin_h=sin_h,
        moving=moving,
        _rh=rh,
        _parts=(vt, vn, at, an),
    )
