"""Interaction-aware speed profiles along predicted paths: the Intelligent Driver Model per hypothesis.

The paths of :mod:`~services.prediction.paths` say *where* a vehicle may go; this module says *how
fast*.  Extrapolating the current acceleration (``v0 + a t``) is what makes most junction predictions
miss: drivers brake for the vehicle ahead, for a red light and before a turn, and settle at a cruise
speed instead of accelerating for ever.  Each hypothesis is rolled along its path with IDM
(Treiber, Hennecke & Helbing 2000):

    a = a_max [1 - (v / v0)^4 - (s* / g)^2],    s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))

taking the most restrictive of two leaders (the smaller interaction term):

* the nearest other road user on the same path (another vehicle or the ego whose matched node is
  on the path ahead), moving on with its observed acceleration (``leader_accel``: up to
  ``LEAD_V_MAX``, or braking to a stop; a queue that moves off, a leader braking for what the model
  does not see; at its current speed without it);
* a standing leader at a stop line of the path whose light is red (if the vehicle can still stop
  braking at most ``hard_decel``) or yellow (if it can stop comfortably, at ``b``), or at the entry of
  a junction connector governed by a stop sign of the map (unless the vehicle is already at the line).

The desired speed ``v0(s)`` is the cruise speed lowered ahead of curves: ``min_j sqrt(vt_j^2 + 2 b
(S_j - s))`` over the path nodes ``j`` ahead, ``vt_j = min(cruise, sqrt(a_lat / kappa_j))`` with
``kappa_j`` the node's lane curvature; the cruise speed comes from the observed speed and
acceleration (:func:`cruise_speeds`).  What the model cannot see (a driver yielding, a leader in
another lane) still shows in the observed acceleration: the difference between it and the model's
first-step acceleration is kept as a residual that decays over ``residual_tau``.  The driver
parameters are unknown to an observer: they take the middle of plausible ranges (the defaults below).

Everything is vectorised over hypotheses; the only loop is over the ``n`` time steps (the look-ups
of the loop use padded flat arrays, so a step is a fixed handful of numpy calls).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INF = np.inf
FAR = 1e9
"""Gap standing in for "no leader", m."""
LEAD_V_MAX = 15.0
"""A leader moving off accelerates up to this speed, m/s."""


@dataclass(frozen=True)
class IdmParams:
    """Typical-driver IDM parameters (SI units)."""

    a_max: float = 2.0
    """maximum acceleration, m/s^2"""
    a_max_inverse: float = 2.5
    """maximum acceleration assumed when inferring the desired speed from the observed one, m/s^2"""
    b: float = 3.0
    """comfortable deceleration, m/s^2"""
    speed_factor: float = 0.875
    """desired speed / lane limit of a vehicle whose cruise speed cannot be observed (standing, crawling)"""
    crawl_ratio: float = 0.35
    """below this share of the lane limit a vehicle is crawling, not cruising"""
    T: float = 1.4
    """desired time gap, s"""
    s0: float = 2.25
    """minimum gap to a vehicle, m"""
    s0_stop: float = 1.5
    """minimum gap of the front bumper to a stop line, m"""
    at_line: float = 2.0
    """a vehicle whose front is this close to a stop sign's line has stopped there and moves off, m"""
    hard_decel: float = 6.0
    """a red light is obeyed when stopping needs at most this deceleration, m/s^2"""
    a_lat: float = 3.0
    """lateral acceleration drivers keep to in curves, m/s^2"""
    residual_tau: float = 1.0
    """decay time of the observed-minus-model acceleration, s"""
    emergency_decel: float = 9.0
    """the model never brakes harder than this, m/s^2"""
    leader_accel: bool = True
    """the leader keeps its observed acceleration over the horizon (up to ``LEAD_V_MAX``, or braking to a
    stop) instead of its current speed: a queue moving off, a leader braking for what the model does not see"""


def curve_speeds(kappa: np.ndarray, a_lat: float) -> np.ndarray:
    """Speed holding lateral acceleration ``a_lat`` at curvature ``kappa`` (inf on straights), m/s."""
    k = np.abs(kappa)
    return np.where(k > 1e-4, np.sqrt(a_lat / np.maximum(k, 1e-9)), INF)


def cruise_speeds(v: np.ndarray, a: np.ndarray, limit: np.ndarray, p: IdmParams) -> np.ndarray:
    """Desired speed per hypothesis, from the observed speed and acceleration (IDM's free-road law inverted).

    On a free road IDM accelerates at ``a = a_max (1 - (v / v0)^4)``, so an observed ``a > 0`` means
    ``v0 = v / (1 - a / a_max)^(1/4)`` (``a`` capped at 0.9 ``a_max``); a vehicle that is not
    accelerating is taken to drive at its desired speed (braking is explained by the leaders and curves
    of the model, or by the decaying residual).  The inversion uses the upper end of plausible
    ``a_max`` (``a_max_inverse``: a smaller one overshoots badly when ``a`` is near it); capped at the
    lane limit (or the current speed, when above it).  A vehicle crawling below ``crawl_ratio`` x the
    limit is held by something (a queue, a yield), not cruising: it wants ``speed_factor`` x the limit.
    """
    acc = np.clip(a, 0.0, 0.9 * p.a_max_inverse)
    v0 = np.maximum(v, 0.0) / (1.0 - acc / p.a_max_inverse) ** 0.25
    v0 = np.where(v < p.crawl_ratio * limit, np.maximum(v0, p.speed_factor * limit), v0)
    return np.minimum(v0, np.maximum(limit, v))


def idm_profiles(
    S: np.ndarray,
    vt: np.ndarray,
    v0: np.ndarray,
    lead_gap: np.ndarray,
    lead_v: np.ndarray,
    stop_gap: np.ndarray,
    n: int,
    dt: float,
    p: IdmParams = IdmParams(),
    a0: np.ndarray | None = None,
    lead_a: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(H, n + 1) speeds and distances travelled along the paths.

    ``S`` (H, M): arc length of each path node from the vehicle, m (increasing; pad with +inf);
    ``vt`` (H, M): target speed at each node (cruise and curve speed), m/s;
    ``v0`` (H,): current speed; ``lead_gap`` (H,): bumper-to-bumper gap to the leader now (inf: none);
    ``lead_v`` (H,): its speed; ``stop_gap`` (H,): front bumper to the stop line (inf: none), m;
    ``a0`` (H,): the observed acceleration (NaN: none, e.g. a standing vehicle's start): the model's
    first-step error ``a0 - a_idm(0)`` is kept as a residual decaying with time constant ``p.residual_tau`` (what the model cannot see, e.g. a
    driver yielding, still shows in the first second); ``lead_a`` (H,), when given, accelerates the
    leader from ``lead_v`` (up to ``LEAD_V_MAX``; a negative one brakes it to a stop): a queue
    that moves off, a leader that brakes.
    """
    h, m = S.shape
    v = np.maximum(np.asarray(v0, float), 0.0).copy()
    s = np.zeros(h)
    sq = 2.0 * np.sqrt(p.a_max * p.b)
    finite = np.isfinite(S)
    # desired(s)^2 = min over nodes j ahead of vt_j^2 + 2 b (S_j - s): a reverse running minimum of
    # vt_j^2 + 2 b S_j, looked up at the first node ahead, and the target of the node being driven on.
    W = np.where(finite, vt * vt + 2.0 * p.b * np.where(finite, S, 0.0), INF)
    Q = np.minimum.accumulate(W[:, ::-1], axis=1)[:, ::-1]
    here = np.where(finite, vt * vt, INF)
    top = float(np.max(np.where(finite, S, 0.0))) + 1.0
    span = top + 1.0
    rows = np.arange(h)
    # Rows of the flat search array: a front pad, the nodes (non-finite ones at ``top``), an end pad;
    # each row lies in [span r - 0.25, span r + top + 0.5], so a search for s + span r stays in row r,
    # lands on the end pad (target +inf) past the last node, and index - 1 is the front pad (a copy
    # of the first node's target) before the first: no clipping in the loop.
    shift = span * rows
    flat = np.empty((h, m + 2))
    flat[:, 0], flat[:, 1 : m + 1], flat[:, m + 1] = (
        shift - 0.25,
        np.where(finite, S, top) + shift[:, None],
        shift + top + 0.5,
    )
    flat = flat.ravel()
    Qf = np.empty((h, m + 2))
    Qf[:, 0], Qf[:, 1 : m + 1], Qf[:, m + 1] = INF, Q, INF
    Qf = Qf.ravel()
    here_f = np.empty((h, m + 2))
    here_f[:, 0], here_f[:, 1 : m + 1], here_f[:, m + 1] = here[:, 0] if m else INF, here, INF
    here_f = here_f.ravel()
    # Both leaders as columns, precomputed over time: position ahead of the start and speed; a missing
    # leader stands 1e9 m away (its IDM term vanishes).
    t = dt * np.arange(n)
    lead_gap = np.where(np.isfinite(lead_gap), lead_gap, FAR)
    stop_gap = np.where(np.isfinite(stop_gap), stop_gap, FAR)
    la = np.zeros(h) if lead_a is None else np.asarray(lead_a, float)
    # Accelerating up to LEAD_V_MAX, or braking to a stop: the leader's speed changes for t_cap, then holds.
    t_up = np.clip((LEAD_V_MAX - lead_v)[:, None] / np.maximum(la, 1e-9)[:, None], 0.0, t[None, :])
    t_down = np.clip(lead_v[:, None] / np.maximum(-la, 1e-9)[:, None], 0.0, t[None, :])
    t_cap = np.where(la[:, None] > 0, t_up, np.where(la[:, None] < 0, t_down, 0.0))
    vl_t = lead_v[:, None] + la[:, None] * t_cap
    lead_pos = lead_gap[:, None] + lead_v[:, None] * t_cap + 0.5 * la[:, None] * t_cap**2 + vl_t * (t - t_cap)
    decay = np.exp(-t / p.residual_tau)
    # Per step, both leaders as (h, 2) columns: position ahead of the start, speed (0: the stop line).
    lead_xy = np.empty((n, h, 2))
    lead_xy[:, :, 0] = lead_pos.T
    lead_xy[:, :, 1] = stop_gap
    lead_vs = np.zeros((n, h, 2))
    lead_vs[:, :, 0] = vl_t.T
    s0 = np.array([p.s0, p.s0_stop])
    twob, hdt = 2.0 * p.b, 0.5 * dt
    out_v, out_s = np.empty((n + 1, h)), np.empty((n + 1, h))
    out_v[0], out_s[0] = v, s
    residual = None
    for k in range(n):
        i = flat.searchsorted(np.minimum(s, top) + shift)
        desired = np.sqrt(np.maximum(np.minimum(Qf[i] - twob * s, here_f[i - 1]), 0.0))
        desired = np.maximum(np.where(desired < INF, desired, v), 0.5)
        free = np.maximum(p.a_max * (1.0 - (v / desired) ** 4), -p.b)
        vc = v[:, None]
        star = s0 + np.maximum(0.0, vc * p.T + vc * (vc - lead_vs[k]) / sq)
        inter = -p.a_max * (star / np.maximum(lead_xy[k] - s[:, None], 0.1)) ** 2
        acc = free + np.minimum(np.minimum(inter[:, 0], inter[:, 1]), 0.0)
        if a0 is not None:
            if residual is None:
                residual = np.where(np.isfinite(a0), np.asarray(a0, float) - acc, 0.0)
            acc = acc + residual * decay[k]
        acc = np.maximum(acc, -p.emergency_decel)
        v_next = np.maximum(v + acc * dt, 0.0)
        s = s + (v + v_next) * hdt  # = 0.5 (v + v_next) dt exactly (halving is exact)
        v = out_v[k + 1] = v_next
        out_s[k + 1] = s
    return np.ascontiguousarray(out_v.T), np.ascontiguousarray(out_s.T)


def lane_curvatures(heading: np.ndarray, s: np.ndarray, lane: np.ndarray, n_lanes: int, window: int = 5) -> np.ndarray:
    """Per lane, the largest |curvature| of its nodes (heading change per metre, smoothed over ``window`` nodes).

    Built once per map (a loop over lanes is fine here); nodes of a lane are contiguous.
    """
    kappa = np.zeros(n_lanes)
    starts = np.flatnonzero(np.r_[True, lane[1:] != lane[:-1]])
    ends = np.r_[starts[1:], len(lane)]
    for a, b in zip(starts, ends, strict=True):
        if b - a < 2:
            continue
        dh = np.abs(np.angle(np.exp(1j * np.diff(heading[a:b])))) / np.maximum(np.abs(np.diff(s[a:b])), 1e-6)
        w = min(len(dh), window)
        k = np.convolve(dh, np.ones(w) / w, mode="valid")
        kappa[lane[a]] = max(kappa[lane[a]], float(k.max()))
    return kappa


def first_hit(hit: np.ndarray) -> np.ndarray:
    """Per row of a boolean (H, M) array, the first column ``j >= 1`` that is True; -1 where none."""
    hit = hit.copy()
    hit[:, 0] = False
    j = np.argmax(hit, axis=1)
    return np.where(hit[np.arange(len(hit)), j], j, -1)
