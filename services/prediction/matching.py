"""Heading-aware pose-to-node matching on an R-tree (paper Section III-D).

An ``rtree`` index holds every dense-graph node as a point.  :meth:`NodeMatcher.match` returns
the nearest node within ``max_distance`` whose heading lies within ``max_heading_error``
(default 60 deg) of the pose's yaw, so a vehicle is never put on the opposite-direction lane;
None when there is none.  :meth:`NodeMatcher.match_many` answers a batch with one
``intersection_v`` call.
"""

from __future__ import annotations

import math

import numpy as np
import rtree.index

from services.prediction.graph import DenseLaneGraph


class NodeMatcher:
    """R-tree over the node positions of a :class:`DenseLaneGraph`."""

    def __init__(
        self, graph: DenseLaneGraph, *, max_distance: float = 5.0, max_heading_error: float = math.radians(60.0)
    ) -> None:
        self.graph = graph
        self.max_distance = max_distance
        self.max_heading_error = max_heading_error
        props = rtree.index.Property()
        props.dimension = 2
        pts = zip(graph.x.tolist(), graph.y.tolist(), strict=True)
        stream = ((i, (x, y, x, y), None) for i, (x, y) in enumerate(pts))
        self.tree = rtree.index.Index(stream, properties=props) if graph.n_nodes else rtree.index.Index()

    def match(self, x: float, y: float, yaw: float) -> int | None:
        """Nearest node within ``max_distance`` heading within ``max_heading_error`` of ``yaw``, or None."""
        return self.match_many(np.array([x]), np.array([y]), np.array([yaw]))[0]

    def match_many(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> list[int | None]:
        """:meth:`match` for arrays of poses (non-finite poses give None)."""
        x, y, yaw = (np.asarray(v, dtype=float).ravel() for v in (x, y, yaw))
        out: list[int | None] = [None] * len(x)
        ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
        if not ok.any() or self.graph.n_nodes == 0:
            return out
        r = self.max_distance
        q = np.flatnonzero(ok)
        mins = np.column_stack([x[q] - r, y[q] - r])
        maxs = np.column_stack([x[q] + r, y[q] + r])
        ids, counts = self.tree.intersection_v(mins, maxs)
        ids, counts = ids.astype(np.int64), counts.astype(np.int64)
        if len(ids) == 0:
            return out
        owner = np.repeat(np.arange(len(q)), counts)
        g = self.graph
        d2 = (g.x[ids] - x[q][owner]) ** 2 + (g.y[ids] - y[q][owner]) ** 2
        dh = np.abs(np.angle(np.exp(1j * (g.heading[ids] - yaw[q][owner]))))
        good = (d2 <= r * r) & (dh <= self.max_heading_error)
        ids, owner, d2 = ids[good], owner[good], d2[good]
        # Nearest per query: sort by (owner, distance), keep the first of each owner.
        order = np.lexsort((d2, owner))
        ids, owner = ids[order], owner[order]
        first = np.ones(len(owner), dtype=bool)
        first[1:] = owner[1:] != owner[:-1]
        for o, i in zip(owner[first].tolist(), ids[first].tolist(), strict=True):
            out[int(q[o])] = int(i)
        return out
