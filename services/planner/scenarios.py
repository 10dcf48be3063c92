"""Synthetic planning scenes shared by the benchmark, the demo and the behaviour tests.

The standard scene (issue #2's benchmark): a gently curved 125 m reference line through the
centre of the ego's lane, ego at 10 m/s, obstacles of 4.5 x 1.8 m - parked cars at the right
kerb, vehicles moving along the lanes (same direction in the ego's lane and the lane to its
left, one oncoming beyond it).
"""

from __future__ import annotations

import msgspec
import numpy as np

from schemas.planner import EgoState, Obstacle, PlanOptions, PlanRequest, Polyline, RoadBounds, StopPoint

LANE_WIDTH = 3.5  # m
EGO_S = 20.0  # m, ego position along the standard path


def curved_path(length: float = 125.0, step: float = 1.0, amplitude: float = 6.0, wavelength: float = 250.0):
    """A gently curved centreline: y = A sin(2 pi x / wavelength) (max curvature ~ A (2pi/wl)^2)."""
    x = np.arange(0.0, length + 1e-9, step)
    y = amplitude * np.sin(2.0 * np.pi * x / wavelength)
    return x, y


def _pose(x, y, s: float, d: float):
    """Map pose of Frenet (s, d) on a polyline (piecewise linear; good enough for scene set-up)."""
    seg = np.hypot(np.diff(x), np.diff(y))
    cs = np.concatenate([[0.0], np.cumsum(seg)])
    i = int(np.clip(np.searchsorted(cs, s) - 1, 0, len(seg) - 1))
    h = np.arctan2(y[i + 1] - y[i], x[i + 1] - x[i])
    w = (s - cs[i]) / seg[i]
    px, py = x[i] + w * (x[i + 1] - x[i]), y[i] + w * (y[i + 1] - y[i])
    return float(px - d * np.sin(h)), float(py + d * np.cos(h)), float(h)


def vehicle(x, y, s, d, v, oid, *, oncoming=False, kind="vehicle", length=4.5, width=1.8) -> Obstacle:
    """An obstacle at Frenet (s, d) of the polyline, moving along it (or against it) at v."""
    px, py, h = _pose(x, y, s, d)
    return Obstacle(
        id=oid, kind=kind, x=px, y=py, yaw=h + (np.pi if oncoming else 0.0), v=v, length=length, width=width
    )


def standard_request(n_obstacles: int = 10, *, lateral=7, horizons=6, speeds=9, request_id="bench") -> PlanRequest:
    """The benchmark scene with n obstacles (0, 10, 50) and a lateral x horizon x speed grid."""
    x, y = curved_path()
    ego_x, ego_y, ego_h = _pose(x, y, EGO_S, 0.0)
    rng = np.random.default_rng(7)
    obstacles = []
    for i in range(n_obstacles):
        kind = i % 10
        if kind < 5:  # parked at the right kerb
            obstacles.append(
                vehicle(
                    x,
                    y,
                    30.0 + 18.0 * (kind + 5 * (i // 10) / 5) + rng.uniform(-2, 2),
                    -LANE_WIDTH * 0.5 - 1.0,
                    0.0,
                    f"parked{i}",
                )
            )
        elif kind in (5, 6):  # ego lane ahead
            obstacles.append(vehicle(x, y, 40.0 + 25.0 * (kind - 5) + 7.0 * (i // 10), 0.0, 9.0 + kind - 5, f"lead{i}"))
        elif kind == 7:  # left lane
            obstacles.append(vehicle(x, y, 15.0 + 10.0 * (i // 10), LANE_WIDTH, 11.0, f"left{i}"))
        elif kind == 8:  # behind in the ego lane
            obstacles.append(vehicle(x, y, max(EGO_S - 18.0 - 8.0 * (i // 10), 0.0), 0.0, 10.0, f"behind{i}"))
        else:  # oncoming, two lanes to the left
            obstacles.append(
                vehicle(x, y, 90.0 + 10.0 * (i // 10), 2 * LANE_WIDTH, 10.0, f"oncoming{i}", oncoming=True)
            )
    step_d = 1.0
    lat = [step_d * (j - (lateral - 1) / 2) for j in range(lateral)]
    hz = [5.0 - 0.2 * j for j in range(horizons)][::-1]
    spd = [1.38 * (j - (speeds - 1) / 2) for j in range(speeds)]
    return PlanRequest(
        request_id=request_id,
        stamp=0.0,
        ego=EgoState(x=ego_x, y=ego_y, yaw=ego_h, v=10.0, a=0.0, length=4.5, width=1.8),
        reference_path=Polyline(x=x.tolist(), y=y.tolist()),
        road=RoadBounds(left=LANE_WIDTH * 1.5, right=-LANE_WIDTH * 0.5 - 1.5),
        obstacles=obstacles,
        desired_speed=12.0,
        style=0.5,
        options=PlanOptions(dt=0.1, horizon=5.0, horizons=hz, lateral_offsets=lat, speed_offsets=spd),
    )


def straight_request(
    *,
    v=10.0,
    length=150.0,
    obstacles=(),
    stops=(),
    desired_speed=10.0,
    left=5.25,
    right=-1.75,
    request_id="scene",
    **kw,
) -> PlanRequest:
    """A straight reference path along +x with the ego at x = 5 m, for behaviour tests and the demo."""
    x = np.arange(0.0, length + 1e-9, 1.0)
    return PlanRequest(
        request_id=request_id,
        stamp=0.0,
        ego=EgoState(x=5.0, y=0.0, yaw=0.0, v=v),
        reference_path=Polyline(x=x.tolist(), y=np.zeros_like(x).tolist()),
        road=RoadBounds(left=left, right=right),
        obstacles=list(obstacles),
        stops=[StopPoint(x=sx, y=sy, kind=k) for sx, sy, k in stops],
        desired_speed=desired_speed,
        **kw,
    )


def advance_obstacles(obstacles: list[Obstacle], dt: float) -> list[Obstacle]:
    """Move every obstacle dt seconds at constant velocity (static ones stay)."""
    out = []
    for ob in obstacles:
        v = 0.0 if ob.kind == "static" else ob.v
        out.append(msgspec.structs.replace(ob, x=ob.x + v * np.cos(ob.yaw) * dt, y=ob.y + v * np.sin(ob.yaw) * dt))
    return out


def rollout(planner, request: PlanRequest, steps: int, dt: float = 0.1):
    """Planner-only closed loop: replan every dt, the ego follows the plan perfectly.

    Returns the list of (request, reply) pairs. Obstacles move at constant velocity; the ego's
    next state is the chosen trajectory's sample at dt (the previous plan is sent for stitching).
    """
    history = []
    req = request
    for i in range(steps):
        reply = planner.plan(req)
        history.append((req, reply))
        tr = reply.trajectory
        j = round(dt / (tr.t[1] - tr.t[0]))
        ego = msgspec.structs.replace(
            req.ego, x=tr.x[j], y=tr.y[j], yaw=tr.yaw[j], v=max(tr.v[j], 0.0), a=tr.a[j], kappa=tr.kappa[j]
        )
        req = msgspec.structs.replace(
            req,
            request_id=f"{request.request_id}-{i + 1}",
            stamp=req.stamp + dt,
            ego=ego,
            obstacles=advance_obstacles(req.obstacles, dt),
            previous_trajectory=tr,
        )
    return history
