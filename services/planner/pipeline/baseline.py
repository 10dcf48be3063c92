"""The baseline agent's "planner": follow the reference path's centre with IDM speed control.

No lattice, no lateral freedom, no prediction: the ego keeps d = 0 on the reference path and its
speed follows the Intelligent Driver Model (Treiber et al. 2000) behind the nearest obstacle in its
corridor or the nearest stop point, whichever is closer. It answers the same PlanRequest with the
same PlanReply shape as the planner, so the evaluation table can compare the two agents row by row.
"""

from __future__ import annotations

import time

import numpy as np

from schemas.planner import PlanReply, PlanRequest, PlanStats, Trajectory
from services.planner.core.reference_line import ReferenceLine

IDM_A = 1.5  # max acceleration, m/s^2
IDM_B = 2.5  # comfortable deceleration, m/s^2
IDM_T = 1.5  # time gap, s
IDM_S0 = 4.0  # standstill gap, m
IDM_DELTA = 4.0
MAX_DECEL = 8.0  # m/s^2


def idm_accel(v: float, v0: float, gap: float, dv: float) -> float:
    """IDM acceleration at speed v towards v0 with `gap` (m) to a leader closing at dv (m/s)."""
    free = 1.0 - (v / max(v0, 0.1)) ** IDM_DELTA
    if not np.isfinite(gap):
        return IDM_A * free
    s_star = IDM_S0 + max(0.0, v * IDM_T + v * dv / (2.0 * np.sqrt(IDM_A * IDM_B)))
    return IDM_A * (free - (s_star / max(gap, 0.1)) ** 2)


def baseline_plan(req: PlanRequest) -> PlanReply:
    """A lane-following IDM trajectory for the request (status ok, mode velocity_keeping or following)."""
    t0 = time.perf_counter()
    ref = ReferenceLine(req.reference_path.x, req.reference_path.y, extension=60.0)
    e = req.ego
    (s0,), _ = ref.project(e.x, e.y)
    front = s0 + 0.5 * e.length
    # Nearest leader in the corridor (bumper gap, its speed along the path) and nearest stop.
    gap, v_lead = np.inf, 0.0
    if req.obstacles:
        ox = np.array([o.x for o in req.obstacles])
        oy = np.array([o.y for o in req.obstacles])
        so, do = ref.project(ox, oy, s_hint=s0, window=200.0)
        for o, s, d in zip(req.obstacles, so, do, strict=True):
            if s - 0.5 * o.length > front - 0.5 and abs(d) < 0.5 * (e.width + o.width) + 0.3:
                g = s - 0.5 * o.length - front
                if g < gap:
                    _, _, rh, _, _ = ref.sample(s)
                    gap, v_lead = g, max(o.v * float(np.cos(o.yaw - rh)), 0.0)
    mode = "following" if np.isfinite(gap) else "velocity_keeping"
    for st in req.stops:
        (s,), (d,) = ref.project(st.x, st.y)
        if abs(d) < 3.0 and s > front - 1.0 and s - front < gap:
            gap, v_lead, mode = max(s - front, 0.0), 0.0, "stopping"
    # Integrate IDM over the horizon along the path centre (leader at constant speed).
    dt, K = req.options.dt, round(req.options.horizon / req.options.dt) + 1
    s, v, a = np.empty(K), np.empty(K), np.empty(K)
    s[0], v[0] = s0, max(e.v, 0.0)
    rear0 = front + gap  # the leader's rear bumper (or the stop point) at t = 0
    if mode == "stopping":
        rear0 += IDM_S0 - 0.5  # stop 0.5 m before a stop line, not a car's standstill gap
    for k in range(K):
        g = rear0 + v_lead * k * dt - (s[k] + 0.5 * e.length) if np.isfinite(gap) else np.inf
        a[k] = float(np.clip(idm_accel(v[k], req.desired_speed, g, v[k] - v_lead), -MAX_DECEL, IDM_A))
        if k + 1 < K:
            v[k + 1] = max(v[k] + a[k] * dt, 0.0)
            s[k + 1] = s[k] + 0.5 * (v[k] + v[k + 1]) * dt
    x, y, h, kappa, _ = ref.sample(s)
    traj = Trajectory(
        t=(dt * np.arange(K)).tolist(),
        x=x.tolist(),
        y=y.tolist(),
        yaw=h.tolist(),
        v=v.tolist(),
        a=a.tolist(),
        kappa=kappa.tolist(),
        stamp=req.stamp,
    )
    stats = PlanStats(
        candidates=1, per_mode={mode: 1}, feasible=1, collision_free=1, compute_ms=(time.perf_counter() - t0) * 1e3
    )
    return PlanReply(
        request_id=req.request_id,
        stamp=req.stamp,
        status="ok",
        mode=mode,
        trajectory=traj,
        stats=stats,
        served_by="baseline",
    )
