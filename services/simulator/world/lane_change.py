"""NPC lane changes: the MOBIL decision and its neighbour search, vectorised over vehicles.

MOBIL ("Minimizing Overall Braking Induced by Lane changes", Kesting, Treiber and Helbing, 2007,
Transportation Research Record 1999, eq. 2-5) decides with the car-following model itself.  With
``a`` the IDM acceleration now and ``ã`` after the change, for the changer ``c``, its new follower
``n`` (in the target lane) and its old follower ``o`` (in its own lane):

* safety criterion (eq. 2): the new follower need not brake harder than ``b_safe``:
  ``ã_n >= -b_safe`` (and the changer itself neither: ``ã_c >= -b_safe``);
* incentive criterion (eq. 3, symmetric rules):
  ``ã_c - a_c + p (ã_n - a_n + ã_o - a_o) > Δa_th + a_bias``, with the politeness ``p``, the
  switching threshold ``Δa_th`` and a bias ``a_bias`` (negative for a lane the route needs:
  a *route-required* change, here away from a lane that dead-ends, positive towards such a lane).

The traffic model adds what MOBIL leaves to the simulation: per-driver ``p`` and ``Δa_th``;
changes only on non-junction lanes, never within ``junction_clearance`` m (plus the distance the
manoeuvre covers) of a junction either way, only above ``min_speed``, at most one per driver every
``cooldown`` s, decisions re-evaluated every ``period`` s (staggered over the vehicles); the
ego as a new follower gets a stricter ``ego_safe_decel`` and at least a 1 s gap.  The manoeuvre
itself (a smooth lateral move over the driver's ``duration``) is executed by
:class:`~services.simulator.world.traffic.Traffic`.

Bodies are the rows of a (lane, s)-sorted table (``skey = lane * KEY + s``), NPCs, the ego and the
"ghosts" of vehicles still leaving a lane: :func:`neighbours` finds, for many query points at once,
the nearest body ahead and behind on a lane, looking one lane further (the lane's first successor
ahead, its first predecessor behind) when the lane itself has none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KEY = 1e5  # lane stride of the sort key; every lane is shorter than this
INF = np.inf


@dataclass(frozen=True)
class LaneChangeParams:
    """MOBIL parameters (uniform ranges are drawn per driver) and the execution rules."""

    politeness: tuple[float, float] = (0.1, 0.5)  # p, dimensionless (Kesting et al.: 0..0.5)
    threshold: tuple[float, float] = (0.15, 0.35)  # Δa_th, m/s^2 (Kesting et al.: 0.1..0.2 plus)
    duration: tuple[float, float] = (3.0, 5.0)  # s of lateral movement
    safe_decel: float = 4.0  # b_safe, m/s^2 (Kesting et al.: 4)
    ego_safe_decel: float = 1.5  # m/s^2 for the ego as the new follower (we do not know its planner)
    ego_time_gap: float = 1.0  # s: minimum gap in front of the ego
    route_bias: float = 1.0  # m/s^2 towards a lane that does not dead-end, away from one that does
    junction_clearance: float = 20.0  # m from any junction, before and after
    min_speed: float = 3.0  # m/s
    cooldown: float = 6.0  # s after a change before the next decision
    period: float = 0.5  # s between decisions of one driver


def idm(v, v0, gap, v_lead, amax, bcomf, s0, T):
    """IDM acceleration (Treiber et al. 2000): ``a [1 - (v/v0)^4 - (s*/s)^2]``; an infinite gap is free road."""
    free = amax * (1.0 - (v / np.maximum(v0, 0.1)) ** 4)
    dv = v - v_lead
    sstar = s0 + np.maximum(0.0, v * T + v * dv / (2.0 * np.sqrt(amax * bcomf)))
    finite = np.isfinite(gap)
    inter = np.where(finite, amax * (sstar / np.maximum(np.where(finite, gap, 1.0), 0.1)) ** 2, 0.0)
    return free - inter


def neighbours(order, skey, o_lane, o_s, lane_q, s_q, succ0, pred0, length):
    """Nearest bodies ahead of and behind each query (lane_q, s_q).

    Returns (ahead index, centre distance ahead, behind index, centre distance behind); indices
    are rows of the body table (-1 and an infinite distance where there is none).
    """
    m = len(skey)
    q = lane_q * KEY + s_q
    pos = np.searchsorted(skey, q, side="right")
    j = order[np.minimum(pos, m - 1)]
    ok = (pos < m) & (o_lane[j] == lane_q)
    ahead = np.where(ok, j, -1)
    d_ahead = np.where(ok, o_s[j] - s_q, INF)
    # Nobody further on this lane: the first body on its first successor.
    nx = succ0[lane_q]
    p2 = np.searchsorted(skey, nx * KEY, side="left")
    j2 = order[np.minimum(p2, m - 1)]
    ok2 = ~ok & (nx >= 0) & (p2 < m) & (o_lane[j2] == nx)
    ahead = np.where(ok2, j2, ahead)
    d_ahead = np.where(ok2, length[lane_q] - s_q + o_s[j2], d_ahead)
    # Behind: the body before the query on this lane, else the last one on its first predecessor.
    pb = np.searchsorted(skey, q, side="left") - 1
    jb = order[np.maximum(pb, 0)]
    okb = (pb >= 0) & (o_lane[jb] == lane_q)
    behind = np.where(okb, jb, -1)
    d_behind = np.where(okb, s_q - o_s[jb], INF)
    pv = pred0[lane_q]
    p3 = np.searchsorted(skey, (pv + 1) * KEY, side="left") - 1
    j3 = order[np.maximum(p3, 0)]
    ok3 = ~okb & (pv >= 0) & (p3 >= 0) & (o_lane[j3] == pv)
    behind = np.where(ok3, j3, behind)
    d_behind = np.where(ok3, s_q + length[np.maximum(pv, 0)] - o_s[j3], d_behind)
    return ahead, d_ahead, behind, d_behind


def mobil(
    *,
    v_c,
    v0_c,
    par_c,
    a_c,
    gap_new_lead,
    v_new_lead,
    gap_new_follow,
    v_new_follow,
    v0_new_follow,
    par_new_follow,
    gap_follow_lead,
    gap_old_follow,
    v_old_follow,
    v0_old_follow,
    par_old_follow,
    gap_old_lead,
    v_old_lead,
    length_c,
    politeness,
    threshold,
    bias,
    safe_decel,
):
    """MOBIL for a set of (changer, target lane) pairs (module doc): (incentive margin, safe).

    ``par_*`` are (amax, bcomf, s0, T) tuples of arrays; gaps are bumper to bumper (infinite where
    there is no such vehicle; a missing follower has zero speed and its terms vanish);
    ``gap_follow_lead`` is the new follower's current gap to the new leader.  ``safe_decel`` may
    vary per pair.  The margin is ``ã_c - a_c + p (Δa_n + Δa_o) - Δa_th - bias``: change when > 0.
    """
    at_c = idm(v_c, v0_c, gap_new_lead, v_new_lead, *par_c)
    has_n = np.isfinite(gap_new_follow)
    gn = np.where(has_n, gap_new_follow, 1.0)
    at_n = np.where(has_n, idm(v_new_follow, v0_new_follow, gn, v_c, *par_new_follow), 0.0)
    a_n = np.where(has_n, idm(v_new_follow, v0_new_follow, gap_follow_lead, v_new_lead, *par_new_follow), 0.0)
    has_o = np.isfinite(gap_old_follow)
    go = np.where(has_o, gap_old_follow, 1.0)
    a_o = np.where(has_o, idm(v_old_follow, v0_old_follow, go, v_c, *par_old_follow), 0.0)
    through = np.where(has_o, go + length_c + gap_old_lead, INF)
    at_o = np.where(has_o, idm(v_old_follow, v0_old_follow, through, v_old_lead, *par_old_follow), 0.0)
    margin = at_c - a_c + politeness * (at_n - a_n + at_o - a_o) - threshold - bias
    safe = (at_n >= -safe_decel) & (at_c >= -safe_decel) & (gap_new_lead > par_c[2]) & (~has_n | (gn > 1.0))
    return margin, safe
