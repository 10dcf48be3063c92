"""Terminal conditions of the four driving modes (paper section II-A) as longitudinal profile sets.

When each mode is active (all active modes are sampled every cycle; lowest cost wins):
  velocity_keeping  always. Quartic to [s'_d + Delta s'_j, 0] at T_i (eq. 9), s'_d = the desired
                    speed capped by the curvature ahead (v^2 |kappa| <= a_lat_max, with room to brake).
  stopping          an active stop point lies within reach ahead (red light, yellow that can still
                    be stopped for, stop sign, goal). Quintic to [s_d - Delta s_j, 0, 0] at T_i (eq. 5),
                    s_d = stop point minus half the ego length (the front bumper stops at the point).
  following         a lead (nearest obstacle ahead in the ego's corridor, not oncoming). Quintic to
                    eq. 6: s_j = s_pv(T) - [D0 + tau s'_pv(T)] - Delta s_j, s'_j = s'_pv(T) +- Delta s'
                    - tau s''_pv(T), s''_j = s''_pv(T); s are centres, so half lengths are added to D0.
  merging           a target lane is given. Quintic to s_j = (s_pv(T) + s_fv(T))/2, s'_j and s''_j the
                    means likewise (eq. 7), d_j = the target lane's centre; with only a lead (follower)
                    the gap target sits behind (ahead of) it; with neither, velocity keeping into the lane.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.planner.core import polynomials as poly


@dataclass
class LonSet:
    """P longitudinal profiles: coefficients, terminal time, mode, and the deviation cost inputs."""

    coef: list = field(default_factory=list)  # (6,) arrays
    T: list = field(default_factory=list)
    mode: list = field(default_factory=list)
    deviation: list = field(default_factory=list)  # (s_d - s_j)^2 or (s'_d - s'_j)^2
    velocity_keeping: list = field(default_factory=list)  # bool: deviation is a speed deviation
    lateral: list = field(default_factory=list)  # allowed terminal d_j for this profile (array)
    target_s: list = field(default_factory=list)  # terminal s_j (NaN for velocity keeping)
    target_v: list = field(default_factory=list)  # terminal s'_j

    def add(self, coef, T, mode, deviation, vk, lateral, target_s, target_v):
        n = coef.shape[0]
        self.coef.append(coef)
        self.T.append(np.broadcast_to(np.asarray(T, dtype=float), (n,)))
        self.mode += [mode] * n
        self.deviation.append(np.broadcast_to(np.asarray(deviation, dtype=float), (n,)))
        self.velocity_keeping += [vk] * n
        self.lateral += [np.asarray(lateral, dtype=float)] * n
        self.target_s.append(np.broadcast_to(np.asarray(target_s, dtype=float), (n,)))
        self.target_v.append(np.broadcast_to(np.asarray(target_v, dtype=float), (n,)))

    def finish(self):
        """Concatenate into arrays."""
        self.coef = np.concatenate(self.coef) if self.coef else np.zeros((0, 6))
        self.T = np.concatenate(self.T) if self.T else np.zeros(0)
        self.deviation = np.concatenate(self.deviation) if self.deviation else np.zeros(0)
        self.target_s = np.concatenate(self.target_s) if self.target_s else np.zeros(0)
        self.target_v = np.concatenate(self.target_v) if self.target_v else np.zeros(0)
        self.velocity_keeping = np.asarray(self.velocity_keeping, dtype=bool)
        return self


@dataclass(frozen=True)
class Start:
    """Frenet start state (s, s', s'') and (d, d', d'')."""

    s: float
    s_dot: float
    s_ddot: float
    d: float
    d_dot: float
    d_ddot: float


def velocity_keeping(lon: LonSet, st: Start, v_target: float, horizons, speed_offsets, lateral):
    """Quartics to every (T_i, s'_d + Delta s'_j), speeds clipped at 0 and duplicates removed."""
    T, dv = np.meshgrid(np.asarray(horizons, float), np.asarray(speed_offsets, float), indexing="ij")
    vT = np.maximum(v_target + dv, 0.0)
    T, vT = _unique_pairs(T.ravel(), vT.ravel())
    coef = poly.quartic(st.s, st.s_dot, st.s_ddot, vT, 0.0, T)
    lon.add(coef, T, "velocity_keeping", (v_target - vT) ** 2, True, lateral, np.nan, vT)


def stopping(lon: LonSet, st: Start, s_d: float, horizons, stop_offsets, lateral):
    """Quintics to [max(s_d - Delta s_j, s_0), 0, 0] at every T_i."""
    T, ds = np.meshgrid(np.asarray(horizons, float), np.asarray(stop_offsets, float), indexing="ij")
    sT = np.maximum(s_d - ds, st.s)
    T, sT = _unique_pairs(T.ravel(), sT.ravel())
    coef = poly.quintic(st.s, st.s_dot, st.s_ddot, sT, 0.0, 0.0, T)
    lon.add(coef, T, "stopping", (s_d - sT) ** 2, False, lateral, sT, 0.0)


def following(lon: LonSet, st: Start, lead, gap: float, tau: float, horizons, stop_offsets, dv: float, lateral):
    """Quintics of eq. 6 behind the lead; `lead(T)` returns arrays (s_pv, s'_pv, s''_pv) at times T."""
    Th = np.asarray(horizons, dtype=float)
    s_pv, v_pv, a_pv = lead(Th)
    s_nom = s_pv - (gap + tau * v_pv)  # (H,)
    ds = np.asarray(stop_offsets, dtype=float)
    dvs = np.array([-dv, 0.0, dv])
    shape = (Th.size, ds.size, dvs.size)
    T = np.broadcast_to(Th[:, None, None], shape).ravel()
    nom = np.broadcast_to(s_nom[:, None, None], shape).ravel()
    sT = np.maximum(nom - np.broadcast_to(ds[None, :, None], shape).ravel(), st.s)
    vT = np.maximum(np.broadcast_to((v_pv - tau * a_pv)[:, None, None] + dvs[None, None, :], shape).ravel(), 0.0)
    aT = np.broadcast_to(np.where(v_pv > 0.1, a_pv, 0.0)[:, None, None], shape).ravel()
    coef = poly.quintic(st.s, st.s_dot, st.s_ddot, sT, vT, aT, T)
    lon.add(coef, T, "following", (nom - sT) ** 2, False, lateral, sT, vT)


def merging(lon: LonSet, st: Start, pv, fv, gap_pv, gap_fv, tau, v_target, horizons, stop_offsets, dv, d_target):
    """Quintics of eq. 7 into the gap between pv and fv (callables of T, or None)."""
    offsets = sorted({0.0, *(-o for o in stop_offsets), *stop_offsets})
    for T in horizons:
        if pv is None and fv is None:
            vT = np.maximum(v_target + np.array([-dv, 0.0, dv]), 0.0)
            coef = poly.quartic(st.s, st.s_dot, st.s_ddot, vT, 0.0, T)
            lon.add(coef, T, "merging", (v_target - vT) ** 2, True, [d_target], np.nan, vT)
            continue
        if pv is not None and fv is not None:
            (sp, vp, ap), (sf, vf, af) = pv(T), fv(T)
            s_nom, v_nom, a_nom = 0.5 * (sp + sf), 0.5 * (vp + vf), 0.5 * (ap + af)
        elif pv is not None:
            sp, vp, ap = pv(T)
            s_nom, v_nom, a_nom = sp - (gap_pv + tau * vp), vp, ap
        else:
            sf, vf, af = fv(T)
            s_nom, v_nom, a_nom = sf + (gap_fv + tau * vf), vf, af
        for ds in offsets:
            sT = max(s_nom + ds, st.s)
            vT = np.maximum(v_nom + np.array([-dv, 0.0, dv]), 0.0)
            coef = poly.quintic(st.s, st.s_dot, st.s_ddot, sT, vT, a_nom, T)
            lon.add(coef, T, "merging", (s_nom - sT) ** 2, False, [d_target], sT, vT)


def _unique_pairs(a: np.ndarray, b: np.ndarray):
    """Drop duplicate (a, b) pairs (equal to 1e-9), keeping the first of each in order."""
    first: dict = {}
    for i, key in enumerate(zip(np.round(a, 9).tolist(), np.round(b, 9).tolist(), strict=True)):
        first.setdefault(key, i)
    idx = np.fromiter(first.values(), dtype=np.intp, count=len(first))
    return a[idx], b[idx]
