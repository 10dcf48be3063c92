"""Lane-change hypotheses: evidence, probability rule and the path that joins the adjacent lane (issue #4).

A vehicle matched to node ``i`` of the dense graph (:mod:`~services.prediction.graph`) has a
lateral offset ``d`` from the lane centre (left positive, along the node's left normal) and a
lateral rate from its heading relative to the lane, ``d_dot = v sin(yaw - heading_i)`` (the
simulator's vehicles, and a tracked object's yaw, point along their velocity: no history needed).
Towards side ``side`` (+1 left, -1 right; the graph's ``left`` / ``right`` neighbour exists) the
evidence is ``r = side * d_dot`` (m/s) and ``o = side * d`` (m), and

    p_change = sigmoid(b0 + b_rate r + b_offset o)        (logistic regression)

with the coefficients of :class:`LaneChangeModel` fitted by :func:`fit_logistic` (maximum
likelihood, Newton / IRLS) on the simulator's data (``paas bench prediction --fit-lane-change``:
label = the lane-change hypothesis came true, i.e. had the smallest FDE@3 s of the vehicle's
hypotheses).  Only a vehicle with ``p_change >= min_probability`` gets the hypothesis (so a vehicle
without lateral evidence is predicted exactly as before); its keep-lane hypotheses share ``1 - p``.

The path of the hypothesis follows the target lane's centreline (its paths from the neighbour
node, as for any vehicle), shifted sideways by the offset still to cover, which decays with the
cubic smoothstep ``S(f) = 3 f^2 - 2 f^3`` (the minimum-jerk-like lateral profile the simulator's
drivers and many lane-change models use): the vehicle at lateral position ``o`` towards a lane
``W`` m away is at phase ``f0 = S^-1(o / W)`` of the manoeuvre; the remaining ``1 - f0`` of it
takes ``T (1 - f0)`` seconds, ``T`` estimated from the rate (``r = W S'(f0) / T``) when the phase
says enough, else ``duration``; over the arc length ``s`` of the target path the offset is
``W (1 - S(f0 + (1 - f0) s / L))`` with ``L = v T (1 - f0)`` metres.  Pure pursuit
(:mod:`~services.prediction.rollout`) then drives along it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.prediction.graph import DenseLaneGraph


@dataclass(frozen=True)
class LaneChangeModel:
    """Coefficients of the logistic rule and the manoeuvre's shape."""

    # Fitted by fit_logistic on 3304 candidates (97 came true) of the five default quality scenarios,
    # seeds 1 and 3, 60 s each (`paas bench prediction --fit-lane-change --seeds 1 3`; held out: 11, 12),
    # before leaders kept their acceleration (IdmParams.leader_accel); refitted with it: -4.28, 6.57, 5.06,
    # Brier / NLL 0.0161 / 0.0831 against 0.0161 / 0.0833 with these (base rate: 0.0259 / 0.1228).
    b0: float = -4.09  # intercept
    b_rate: float = 6.13  # per m/s of lateral rate towards the neighbour lane
    b_offset: float = 4.54  # per m of lateral offset towards it
    min_probability: float = 0.05  # below: no lane-change hypothesis
    min_speed: float = 2.0  # m/s: slower vehicles do not change lanes (the simulator: 3)
    duration: float = 4.0  # s, a whole manoeuvre when the rate says nothing (simulator: 3-5 s)
    min_duration: float = 2.0  # s, bounds of the estimate from the rate
    max_duration: float = 6.0
    min_length: float = 5.0  # m, shortest remaining manoeuvre
    max_paths: int = 2  # target-lane paths kept per hypothesis side (most probable)


_F = np.linspace(0.0, 1.0, 201)
_S = 3.0 * _F**2 - 2.0 * _F**3


def smoothstep(f: np.ndarray) -> np.ndarray:
    """``S(f) = 3 f^2 - 2 f^3`` on [0, 1] (clipped outside)."""
    f = np.clip(f, 0.0, 1.0)
    return f * f * (3.0 - 2.0 * f)


def smoothstep_inverse(u: np.ndarray) -> np.ndarray:
    """``f`` with ``S(f) = u`` (u clipped to [0, 1]; table of 201 points, linear in between)."""
    return np.interp(np.clip(u, 0.0, 1.0), _S, _F)


def sigmoid(z: np.ndarray) -> np.ndarray:
    """Logistic function, stable for large |z|."""
    z = np.asarray(z, float)
    return np.where(z >= 0, 1.0 / (1.0 + np.exp(-np.abs(z))), np.exp(-np.abs(z)) / (1.0 + np.exp(-np.abs(z))))


def lateral_state(
    graph: DenseLaneGraph, nodes: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(d, d_dot): offset left of the matched node's lane centre (m) and lateral rate ``v sin(yaw - heading)`` (m/s)."""
    h = graph.heading[nodes]
    dx, dy = x - graph.x[nodes], y - graph.y[nodes]
    d = -np.sin(h) * dx + np.cos(h) * dy
    return d, v * np.sin(yaw - h)


def features(d: np.ndarray, d_dot: np.ndarray, side: np.ndarray | float) -> np.ndarray:
    """(K, 2) evidence towards ``side``: rate ``r`` and offset ``o``."""
    return np.column_stack([side * d_dot, side * d])


def probability(model: LaneChangeModel, rate: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """``sigmoid(b0 + b_rate r + b_offset o)``."""
    return sigmoid(model.b0 + model.b_rate * np.asarray(rate, float) + model.b_offset * np.asarray(offset, float))


def candidates(
    model: LaneChangeModel,
    graph: DenseLaneGraph,
    nodes: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    yaw: np.ndarray,
    v: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """Vehicles (rows of the inputs) that get a lane-change hypothesis.

    Returns (rows, side, target node, probability, W, o, r): at most one side per vehicle (the more
    probable), only where the neighbour exists, ``v >= min_speed`` and ``p >= min_probability``.
    """
    near = np.flatnonzero(((graph.left[nodes] >= 0) | (graph.right[nodes] >= 0)) & (v >= model.min_speed))
    if not len(near):  # no vehicle next to a same-direction lane: nothing to do (e.g. all of Town01)
        z = np.zeros(0, np.int64)
        return z, z, z, np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0)
    if len(near) < len(nodes):
        sub = candidates(model, graph, nodes[near], x[near], y[near], yaw[near], v[near])
        return (near[sub[0]], *sub[1:])
    d, d_dot = lateral_state(graph, nodes, x, y, yaw, v)
    best_p = np.full(len(nodes), -1.0)
    best_side = np.zeros(len(nodes), np.int64)
    for side, table in ((1, graph.left), (-1, graph.right)):
        tgt = table[nodes]
        p = np.where((tgt >= 0) & (v >= model.min_speed), probability(model, side * d_dot, side * d), -1.0)
        better = p > best_p
        best_p = np.where(better, p, best_p)
        best_side = np.where(better, side, best_side)
    rows = np.flatnonzero((best_side != 0) & (best_p >= 0.0) & (best_p >= model.min_probability))
    side = best_side[rows]
    n = nodes[rows]
    target = np.where(side > 0, graph.left[n], graph.right[n])
    width = np.hypot(graph.x[target] - graph.x[n], graph.y[target] - graph.y[n])
    return rows, side, target, best_p[rows], width, side * d[rows], side * d_dot[rows]


def remaining(
    model: LaneChangeModel, width: np.ndarray, offset: np.ndarray, rate: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(f0, L): phase reached and the remaining manoeuvre length (m) per candidate (see module docstring)."""
    f0 = smoothstep_inverse(offset / np.maximum(width, 1e-3))
    slope = 6.0 * f0 * (1.0 - f0)  # S'(f0)
    informative = f0 >= 0.1
    t_est = width * slope / np.maximum(rate, 0.05)
    T = np.where(informative, np.clip(t_est, model.min_duration, model.max_duration), model.duration)
    return f0, np.maximum(v * T * (1.0 - f0), model.min_length)


def shifted_path(
    X: np.ndarray,
    Y: np.ndarray,
    heading: np.ndarray,
    side: np.ndarray,
    width: np.ndarray,
    f0: np.ndarray,
    length: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Target-lane paths (H, M) shifted towards the vehicle's side by ``W (1 - S(f0 + (1 - f0) s / L))``.

    ``heading`` (H, M) is the target lane's heading at each point, ``side`` the direction of the
    change (the offset is applied along ``-side`` times the left normal), ``s`` the arc length.
    """
    seg = np.hypot(np.diff(X, axis=1), np.diff(Y, axis=1))
    s = np.concatenate([np.zeros((len(X), 1)), np.cumsum(seg, axis=1)], axis=1)
    f = f0[:, None] + (1.0 - f0[:, None]) * s / np.maximum(length[:, None], 1e-6)
    e = -(side * width)[:, None] * (1.0 - smoothstep(f))
    return X - np.sin(heading) * e, Y + np.cos(heading) * e


def fit_logistic(X: np.ndarray, y: np.ndarray, l2: float = 1e-2, iterations: int = 50) -> np.ndarray:
    """Maximum-likelihood logistic regression ``p = sigmoid(b0 + X b)`` by Newton's method (IRLS).

    ``X`` (N, K) features, ``y`` (N,) 0/1 labels; a small ``l2`` ridge on the slopes keeps the
    problem well posed when the classes separate.  Returns ``[b0, b_1, ..., b_K]``.
    """
    X = np.asarray(X, float)
    y = np.asarray(y, float)
    A = np.column_stack([np.ones(len(X)), X])
    beta = np.zeros(A.shape[1])
    ridge = np.full(A.shape[1], float(l2))
    ridge[0] = 0.0
    for _ in range(iterations):
        p = sigmoid(A @ beta)
        grad = A.T @ (p - y) + ridge * beta
        hess = (A * (p * (1.0 - p))[:, None]).T @ A + np.diag(ridge) + 1e-9 * np.eye(A.shape[1])
        delta = np.linalg.solve(hess, grad)
        beta = beta - delta
        if float(np.max(np.abs(delta))) < 1e-8:
            break
    return beta


def brier_nll(p: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Mean Brier score ``(p - y)^2`` and mean NLL ``-log p(y)`` of binary predictions."""
    p = np.clip(np.asarray(p, float), 1e-6, 1.0 - 1e-6)
    y = np.asarray(y, float)
    return float(np.mean((p - y) ** 2)), float(-np.mean(y * np.log(p) + (1.0 - y) * np.log(1.0 - p)))
