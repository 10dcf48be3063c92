"""Heading-aware pose-to-node matching (paper Section III-D).

:meth:`NodeMatcher.match` returns the nearest dense-graph node within ``max_distance`` whose
heading lies within ``max_heading_error`` (default 60 deg) of the pose's yaw, so a vehicle is
never put on the opposite-direction lane; None when there is none.  :meth:`NodeMatcher.match_indices`
answers a batch with a handful of numpy calls: the nodes are bucketed on a uniform grid of cells a
little larger than ``max_distance`` (CSR layout, built once), so every candidate of a pose lies in
the 3 x 3 cells around it; candidates are filtered by exact distance and heading, and the nearest
wins.

Distance ties are real: the last node of a lane and the first node of its successor often sit at
the very same point.  They go to the node that comes first in the order of the ``rtree`` index
built over the nodes (the matcher's original implementation queried that R-tree, whose answers
always list nodes in one fixed depth-first order; the grid keeps that order as a per-node rank so
the matches are unchanged).
"""

from __future__ import annotations

import math

import numpy as np
import rtree.index

from services.prediction.graph import DenseLaneGraph

_NEIGHBOURS = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)


class NodeMatcher:
    """Uniform-grid index over the node positions of a :class:`DenseLaneGraph`."""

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
        n = graph.n_nodes
        self._rank = np.zeros(n, np.int64)
        if not n:
            return
        # The R-tree's fixed answer order, as a rank per node (the distance tie-break).
        lo = np.array([[graph.x.min() - 1.0, graph.y.min() - 1.0]])
        hi = np.array([[graph.x.max() + 1.0, graph.y.max() + 1.0]])
        order = self.tree.intersection_v(lo, hi)[0].astype(np.int64)
        self._rank[order] = np.arange(len(order))
        # Grid cells strictly larger than the search radius: a node within it is at most one cell away.
        self._cell = max(float(max_distance), 1e-3) * (1.0 + 1e-6) + 1e-9
        self._x0, self._y0 = float(graph.x.min()), float(graph.y.min())
        cx = np.floor((graph.x - self._x0) / self._cell).astype(np.int64)
        cy = np.floor((graph.y - self._y0) / self._cell).astype(np.int64)
        self._ncx, self._ncy = int(cx.max()) + 1, int(cy.max()) + 1
        key = cx * self._ncy + cy
        self._nodes = np.argsort(key, kind="stable")
        self._start = np.searchsorted(key[self._nodes], np.arange(self._ncx * self._ncy + 1))

    def match(self, x: float, y: float, yaw: float) -> int | None:
        """Nearest node within ``max_distance`` heading within ``max_heading_error`` of ``yaw``, or None."""
        return self.match_many(np.array([x]), np.array([y]), np.array([yaw]))[0]

    def match_many(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> list[int | None]:
        """:meth:`match` for arrays of poses (non-finite poses give None)."""
        return [None if i < 0 else i for i in self.match_indices(x, y, yaw).tolist()]

    def match_indices(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """:meth:`match` for arrays of poses as an int64 array, -1 for no match (and non-finite poses)."""
        x, y, yaw = (np.asarray(v, dtype=float).ravel() for v in (x, y, yaw))
        out = np.full(len(x), -1, np.int64)
        ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
        if not ok.any() or self.graph.n_nodes == 0:
            return out
        q = np.flatnonzero(ok)
        xq, yq, yawq = x[q], y[q], yaw[q]
        # The 3 x 3 cells around each pose (cells off the grid hold nothing).
        ccx = np.floor((xq - self._x0) / self._cell)[:, None] + _NEIGHBOURS[:, 0]
        ccy = np.floor((yq - self._y0) / self._cell)[:, None] + _NEIGHBOURS[:, 1]
        inside = (ccx >= 0) & (ccx < self._ncx) & (ccy >= 0) & (ccy < self._ncy)
        cell = np.where(inside, ccx * self._ncy + ccy, 0).astype(np.int64).ravel()
        lo = self._start[cell]
        counts = np.where(inside.ravel(), self._start[cell + 1] - lo, 0)
        total = int(counts.sum())
        if total == 0:
            return out
        ends = np.cumsum(counts)
        ids = self._nodes[np.repeat(lo - (ends - counts), counts) + np.arange(total)]
        owner = np.repeat(np.arange(len(q)), counts.reshape(len(q), 9).sum(axis=1))
        g = self.graph
        r = self.max_distance
        d2 = (g.x[ids] - xq[owner]) ** 2 + (g.y[ids] - yq[owner]) ** 2
        near = np.flatnonzero(d2 <= r * r)
        ids, owner, d2 = ids[near], owner[near], d2[near]
        dh = np.abs(np.angle(np.exp(1j * (g.heading[ids] - yawq[owner]))))
        good = dh <= self.max_heading_error
        ids, owner, d2 = ids[good], owner[good], d2[good]
        if not len(ids):
            return out
        # Nearest per pose: sort by (owner, distance, R-tree rank), keep the first of each owner.
        order = np.lexsort((self._rank[ids], d2, owner))
        ids, owner = ids[order], owner[order]
        first = np.ones(len(owner), dtype=bool)
        first[1:] = owner[1:] != owner[:-1]
        out[q[owner[first]]] = ids[first]
        return out
