"""Branch paths over the dense lane graph and their probabilities (paper Section III-D).

:func:`branch_paths` runs a breadth-first search from a vehicle's node along the lane graph
until each path is ``distance`` m long (to the first node at or past it, so lengths are within
one ``step`` of the request) or reaches a dead end.  Every branch point (a lane with several
successors, e.g. the exits of a junction) splits the search, so there is one path per distinct
exit reached within ``distance``.

Probability rule: a branch point shares its parent's probability *uniformly* among its
successors; with ``turn_weighting`` each successor's share is first weighted by turn
plausibility at the current speed, ``w = max(w_min, exp(-max(0, v^2 kappa - a_ok) / a_scale))``,
with ``kappa`` the successor lane's mean curvature (|heading change| / length), so sharp turns
at high speed are penalised but never ruled out.  Optional lane changes (graph built with
lane-change edges) add, at the start node only, one path per adjacent lane with probability
``lane_change_probability`` taken from the keep-lane path.  At most ``max_paths`` paths are kept
(the most probable) and the probabilities are renormalised to sum to 1.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from services.prediction.graph import LANE_CHANGE, DenseLaneGraph


@dataclass(frozen=True)
class BranchPath:
    """One path: node indices in driving order, its length (m), probability and lanes visited."""

    nodes: np.ndarray
    length: float
    probability: float
    lanes: tuple[int, ...]


def lane_curvature(graph: DenseLaneGraph, lane: int) -> float:
    """Mean |curvature| of a lane: |heading change| over its length (1/m)."""
    a, b = graph.lane_first[lane], graph.lane_last[lane]
    dh = abs(math.remainder(float(graph.heading[b] - graph.heading[a]), math.tau))
    return dh / max(float(graph.lane_length[lane]), 1.0)


def turn_weight(speed: float, kappa: float, *, a_ok: float = 3.0, a_scale: float = 3.0, w_min: float = 0.05) -> float:
    """Plausibility of taking a lane of mean curvature ``kappa`` at ``speed`` (lateral-acceleration based)."""
    excess = max(0.0, speed * speed * kappa - a_ok)
    return max(w_min, math.exp(-excess / a_scale))


def branch_paths(
    graph: DenseLaneGraph,
    start: int,
    distance: float,
    *,
    speed: float = 0.0,
    turn_weighting: bool = True,
    max_paths: int = 8,
    lane_change_probability: float = 0.1,
    max_expansions: int = 256,
) -> list[BranchPath]:
    """Paths of about ``distance`` m from node ``start``, one per branch, probabilities summing to 1."""
    distance = max(0.0, float(distance))
    s, lane_of = graph.s, graph.lane
    # Queue items: (lane, entry node, length so far, probability, segments [(a, b) inclusive], lanes).
    roots: list[tuple[int, int, float, float, list[tuple[int, int]], tuple[int, ...]]] = []
    lane0 = int(lane_of[start])
    changes = [int(graph.edge_dst[e]) for e in graph.out_edges(start) if graph.edge_kind[e] == LANE_CHANGE]
    p_keep = max(0.0, 1.0 - lane_change_probability * len(changes)) if changes else 1.0
    roots.append((lane0, start, 0.0, p_keep, [], (lane0,)))
    for dst in changes:
        gap = math.hypot(graph.x[dst] - graph.x[start], graph.y[dst] - graph.y[start])
        lane = int(lane_of[dst])
        roots.append((lane, dst, gap, lane_change_probability, [(start, start)], (lane0, lane)))
    queue = deque(roots)
    done: list[BranchPath] = []
    expansions = 0
    while queue:
        lane, entry, acc, prob, segs, lanes = queue.popleft()
        last = int(graph.lane_last[lane])
        rem = float(s[last] - s[entry])
        succs = graph.lane_successors[lane]
        if acc + rem >= distance or not succs or expansions >= max_expansions:
            if acc + rem >= distance:
                lo, hi = entry, last + 1
                end = lo + int(np.searchsorted(s[lo:hi], s[entry] + (distance - acc) - 1e-9))
                end = min(end, last)
            else:
                end = last
            segs = [*segs, (entry, end)]
            nodes = np.concatenate([np.arange(a, b + 1) for a, b in segs])
            done.append(BranchPath(nodes, acc + float(s[end] - s[entry]), prob, lanes))
            continue
        expansions += 1
        if turn_weighting:
            w = np.array([turn_weight(speed, lane_curvature(graph, j)) for j in succs])
        else:
            w = np.ones(len(succs))
        w = w / w.sum()
        for j, wj in zip(succs, w, strict=True):
            first = int(graph.lane_first[j])
            gap = math.hypot(graph.x[first] - graph.x[last], graph.y[first] - graph.y[last])
            queue.append((j, first, acc + rem + gap, prob * float(wj), [*segs, (entry, last)], (*lanes, j)))
    done.sort(key=lambda p: -p.probability)
    done = done[:max_paths]
    total = sum(p.probability for p in done)
    if total <= 0:
        return [BranchPath(p.nodes, p.length, 1.0 / len(done), p.lanes) for p in done]
    return [BranchPath(p.nodes, p.length, p.probability / total, p.lanes) for p in done]
