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

:class:`PathSearch` gives the same answers for all the vehicles of a frame at once, from search
trees cached per lane and distance bucket (the prediction core's hot path, issue #4).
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


# --- the same search, cached per start node and batched over vehicles --------------------------


@dataclass(frozen=True)
class _Tree:
    """The lane-level search tree of :func:`branch_paths` from one root node, expanded to ``reach`` m.

    Tree nodes are in the search's pop order (breadth first).  Per tree node, ``fdata`` rows
    (see ``_F``): ``gap`` (from the parent lane's last node to this lane's entry; at a root its
    starting length: 0, or the lane change's length), ``rem`` (entry to the lane's last node),
    ``root_p`` (root probability) and ``kappa`` (mean curvature of the lane); ``idata`` rows
    (``_I``): ``entry`` (first graph node driven on the lane), ``last`` (its last node), ``parent``
    (-1 at roots), ``depth``, ``off`` and ``full`` (``flat[off : off + full]``: the graph nodes of the
    path to the lane's last node), ``terminal`` (no successor lane) and ``keep`` (the root that
    stays in the start lane).  A *lane tree* (``root`` = the lane's first node) serves every start
    node of that lane: the keep root is then entered at the start node instead, which only drops
    the first ``start - root`` nodes of every path and shortens the lengths.  ``exact`` is False
    when the tree needs more than ``max_expansions`` expansions (then :meth:`PathSearch.batch`
    falls back to :func:`branch_paths` for the vehicle).
    """

    root: int
    exact: bool
    size: int
    fdata: np.ndarray
    idata: np.ndarray
    flat: np.ndarray
    lanes: tuple[tuple[int, ...], ...]


_F = {name: i for i, name in enumerate(("gap", "rem", "root_p", "kappa"))}
_I = {name: i for i, name in enumerate(("entry", "last", "parent", "depth", "off", "full", "terminal", "keep"))}


@dataclass
class PathBatch:
    """Branch paths of several vehicles: path ``i`` belongs to vehicle ``owner[i]``; per vehicle in rank order.

    ``flat[start[i] : start[i] + count[i]]`` are its graph nodes; ``probability`` and ``length`` as in
    :class:`BranchPath` (bit for bit what :func:`branch_paths` returns); its lanes visited are
    ``lane_sets[lane_set[i]][lane_item[i]]`` (see :meth:`lanes`).
    """

    owner: np.ndarray
    probability: np.ndarray
    length: np.ndarray
    start: np.ndarray
    count: np.ndarray
    flat: np.ndarray
    lane_sets: list[tuple[tuple[int, ...], ...]]
    lane_set: np.ndarray
    lane_item: np.ndarray

    def lanes(self, i: int) -> tuple[int, ...]:
        """Lanes visited by path ``i``."""
        return self.lane_sets[int(self.lane_set[i])][int(self.lane_item[i])]

    def paths_of(self, vehicle: int) -> list[BranchPath]:
        """The paths of one vehicle as :class:`BranchPath` objects."""
        rows = np.flatnonzero(self.owner == vehicle).tolist()
        return [
            BranchPath(
                self.flat[self.start[i] : self.start[i] + self.count[i]],
                float(self.length[i]),
                float(self.probability[i]),
                self.lanes(i),
            )
            for i in rows
        ]


def _empty_batch() -> PathBatch:
    z = np.zeros(0, np.int64)
    return PathBatch(z, np.zeros(0), np.zeros(0), z, z, z, [], z, z)


class PathSearch:
    """:func:`branch_paths` for many vehicles at once, with the search trees cached per lane.

    The search only depends on the distance through comparisons with the lengths at which each
    lane of the tree ends, on the speed through the turn weights, and on the start node through the
    length left on its lane; so the tree of a lane (from its first node) is built once per distance
    bucket (``bucket`` m) and every later request from a node of that lane is answered by
    re-measuring it from the start node, pruning it (a lane of the tree ends a path when its length
    reaches the request or it has no successor) and weighting it, vectorised over all the vehicles
    of a frame.  Start nodes with lane-change edges get a tree of their own (their extra roots).  The results are
    those of :func:`branch_paths` (same paths, order and probabilities, bit for bit).  At most
    ``max_trees`` trees are kept (the oldest dropped first).
    """

    def __init__(
        self,
        graph: DenseLaneGraph,
        *,
        turn_weighting: bool = True,
        max_paths: int = 8,
        lane_change_probability: float = 0.1,
        max_expansions: int = 256,
        bucket: float = 20.0,
        max_trees: int = 4096,
        a_ok: float = 3.0,
        a_scale: float = 3.0,
        w_min: float = 0.05,
    ) -> None:
        self.graph = graph
        self.turn_weighting = turn_weighting
        self.max_paths = max_paths
        self.lane_change_probability = lane_change_probability
        self.max_expansions = max_expansions
        self.bucket = bucket
        self.max_trees = max_trees
        self.a_ok, self.a_scale, self.w_min = a_ok, a_scale, w_min
        self._lane_kappa = np.array([lane_curvature(graph, j) for j in range(len(graph.lane_keys))], float)
        self._trees: dict[tuple[int, int, int], _Tree] = {}
        n_nodes = np.diff(graph.lane_first)
        self._spacing = np.maximum(graph.lane_length, 1e-9) / np.maximum(n_nodes - 1, 1)
        self._lane_change_from = np.zeros(graph.n_nodes, bool)
        self._lane_change_from[graph.edge_src[graph.edge_kind == LANE_CHANGE]] = True

    def tree(self, start: int, distance: float) -> _Tree:
        """The cached tree serving ``start`` up to at least ``distance`` m (its lane's, unless it has lane changes)."""
        return self._trees_for(np.array([start], np.int64), np.array([float(distance)]))[0]

    def _trees_for(self, starts: np.ndarray, dist: np.ndarray) -> list[_Tree]:
        g = self.graph
        b = np.maximum(1, np.ceil(np.maximum(0.0, dist) / self.bucket)).astype(np.int64)
        own = self._lane_change_from[starts]
        lane = g.lane[starts].astype(np.int64)
        # Key: (start node, bucket, 0) for starts with lane changes, else (lane, bucket, 1).
        ident = np.where(own, starts, lane)
        trees = []
        for k, bb, o in zip(ident.tolist(), b.tolist(), own.tolist(), strict=True):
            key = (k, bb, 0 if o else 1)
            t = self._trees.get(key)
            if t is None:
                if o:
                    root, reach = k, bb * self.bucket
                else:
                    # Measured from the lane's first node, lengths are up to a lane longer (+1 m of round-off).
                    root, reach = int(g.lane_first[k]), bb * self.bucket + float(g.lane_length[k]) + 1.0
                if len(self._trees) >= self.max_trees:  # oldest first
                    del self._trees[next(iter(self._trees))]
                t = self._trees[key] = self._build(root, reach, not o)
            trees.append(t)
        return trees

    def _build(self, start: int, reach: float, lane_tree: bool) -> _Tree:
        g = self.graph
        s, lane_of = g.s, g.lane
        lane0 = int(lane_of[start])
        # A lane tree serves start nodes without lane changes: it has the keep root only.
        edges = () if lane_tree else g.out_edges(start)
        changes = [int(g.edge_dst[e]) for e in edges if g.edge_kind[e] == LANE_CHANGE]
        lcp = self.lane_change_probability
        p_keep = max(0.0, 1.0 - lcp * len(changes)) if changes else 1.0
        # Queue items: (lane, entry, acc, gap, parent, root probability, prefix nodes, lanes).
        queue: deque = deque([(lane0, start, 0.0, 0.0, -1, p_keep, np.zeros(0, np.int64), (lane0,))])
        for dst in changes:
            gap = math.hypot(g.x[dst] - g.x[start], g.y[dst] - g.y[start])
            lane = int(lane_of[dst])
            queue.append((lane, dst, gap, gap, -1, lcp, np.array([start], np.int64), (lane0, lane)))
        rows: list[tuple] = []
        pieces: list[np.ndarray] = []
        lanes: list[tuple[int, ...]] = []
        depths: list[int] = []
        expansions = 0
        while queue:
            lane, entry, acc, gap, parent, root_p, prefix, seq = queue.popleft()
            last = int(g.lane_last[lane])
            rem = float(s[last] - s[entry])
            end = acc + rem
            succs = g.lane_successors[lane]
            me = len(rows)
            nodes = np.concatenate([prefix, np.arange(entry, last + 1)])
            depth = depths[parent] + 1 if parent >= 0 else 0
            rows.append((gap, rem, root_p, lane, entry, last, parent, depth, not succs, me == 0))
            depths.append(depth)
            pieces.append(nodes)
            lanes.append(seq)
            if end < reach and succs:
                expansions += 1
                for j in succs:
                    first = int(g.lane_first[j])
                    gap = math.hypot(g.x[first] - g.x[last], g.y[first] - g.y[last])
                    queue.append((j, first, end + gap, gap, me, 0.0, nodes, (*seq, j)))
                if expansions > self.max_expansions:
                    break
        cols = list(zip(*rows, strict=True))
        full = np.array([len(p) for p in pieces], np.int64)
        kappa = self._lane_kappa[np.array(cols[3], np.int64)]
        fdata = np.array([cols[0], cols[1], cols[2], kappa], float)
        idata = np.array([cols[4], cols[5], cols[6], cols[7], np.cumsum(full) - full, full, cols[8], cols[9]], np.int64)
        return _Tree(
            root=start,
            exact=expansions <= self.max_expansions,
            size=len(rows),
            fdata=fdata,
            idata=idata,
            flat=np.concatenate(pieces),
            lanes=tuple(lanes),
        )

    def batch(self, starts: np.ndarray, distances: np.ndarray, speeds: np.ndarray) -> PathBatch:
        """Branch paths of every vehicle ``k`` from node ``starts[k]`` over ``distances[k]`` m at ``speeds[k]``."""
        starts = np.asarray(starts, np.int64)
        dist = np.maximum(0.0, np.asarray(distances, float))
        speeds = np.asarray(speeds, float)
        k = len(starts)
        trees = self._trees_for(starts, dist)
        exact = np.array([t.exact for t in trees], bool) if k else np.zeros(0, bool)
        pieces = [self._batch_exact(np.flatnonzero(exact), trees, starts, dist, speeds)]
        for i in np.flatnonzero(~exact).tolist():
            pieces.append(self._batch_fallback(i, int(starts[i]), float(dist[i]), float(speeds[i])))
        if len(pieces) == 1:
            return pieces[0]
        shift = np.cumsum([0] + [len(p.flat) for p in pieces[:-1]])
        set_shift = np.cumsum([0] + [len(p.lane_sets) for p in pieces[:-1]])
        owner = np.concatenate([p.owner for p in pieces])
        order = np.argsort(owner, kind="stable")
        return PathBatch(
            owner=owner[order],
            probability=np.concatenate([p.probability for p in pieces])[order],
            length=np.concatenate([p.length for p in pieces])[order],
            start=np.concatenate([p.start + sh for p, sh in zip(pieces, shift, strict=True)])[order],
            count=np.concatenate([p.count for p in pieces])[order],
            flat=np.concatenate([p.flat for p in pieces]),
            lane_sets=[ls for p in pieces for ls in p.lane_sets],
            lane_set=np.concatenate([p.lane_set + sh for p, sh in zip(pieces, set_shift, strict=True)])[order],
            lane_item=np.concatenate([p.lane_item for p in pieces])[order],
        )

    def _batch_fallback(self, vehicle: int, start: int, distance: float, speed: float) -> PathBatch:
        paths = branch_paths(
            self.graph,
            start,
            distance,
            speed=speed,
            turn_weighting=self.turn_weighting,
            max_paths=self.max_paths,
            lane_change_probability=self.lane_change_probability,
            max_expansions=self.max_expansions,
        )
        count = np.array([len(p.nodes) for p in paths], np.int64)
        return PathBatch(
            owner=np.full(len(paths), vehicle, np.int64),
            probability=np.array([p.probability for p in paths], float),
            length=np.array([p.length for p in paths], float),
            start=np.cumsum(count) - count,
            count=count,
            flat=np.concatenate([p.nodes for p in paths]).astype(np.int64) if paths else np.zeros(0, np.int64),
            lane_sets=[tuple(p.lanes for p in paths)],
            lane_set=np.zeros(len(paths), np.int64),
            lane_item=np.arange(len(paths)),
        )

    def _batch_exact(
        self, which: np.ndarray, trees: list[_Tree], starts: np.ndarray, dist: np.ndarray, speeds: np.ndarray
    ) -> PathBatch:
        g = self.graph
        sel = [trees[i] for i in which.tolist()]
        if not sel:
            return _empty_batch()
        size = np.array([t.size for t in sel], np.int64)
        flat_size = np.array([len(t.flat) for t in sel], np.int64)
        skip = starts[which] - np.array([t.root for t in sel], np.int64)  # nodes of the lane before the start
        base = np.cumsum(size) - size
        F = np.concatenate([t.fdata for t in sel], axis=1)
        I = np.concatenate([t.idata for t in sel], axis=1)
        tree_of = np.repeat(np.arange(len(sel)), size)
        owner_t = which[tree_of]
        parent_local = I[_I["parent"]]
        parent = np.where(parent_local >= 0, parent_local + base[tree_of], -1)
        d = dist[owner_t]
        keep = I[_I["keep"]] > 0
        entry = np.where(keep, starts[owner_t], I[_I["entry"]])
        last = I[_I["last"]]
        rem = np.where(keep, g.s[last] - g.s[entry], F[_F["rem"]])
        gap = F[_F["gap"]]
        # Probabilities: roots keep theirs; a child gets its parent's times its normalised turn weight.
        if self.turn_weighting:
            v = speeds[owner_t]
            excess = np.maximum(0.0, v * v * F[_F["kappa"]] - self.a_ok)
            w = np.ones(len(parent))
            hot = np.flatnonzero(excess > 0.0)  # math.exp, as turn_weight: numpy's exp may differ by an ulp
            w[hot] = [math.exp(q) for q in (-excess[hot] / self.a_scale).tolist()]
            w = np.maximum(self.w_min, w)
        else:
            w = np.ones(len(parent))
        child = parent >= 0
        group = np.where(child, parent, 0)
        sums = np.bincount(group[child], weights=w[child], minlength=len(parent))
        w = np.where(child, w / np.where(child, sums[group], 1.0), 1.0)
        # Lengths and probabilities level by level, in the search's arithmetic: a lane is entered at
        # the parent's end + gap, and ends rem later.
        prob = F[_F["root_p"]].copy()
        acc = gap.copy()
        end = acc + rem
        depth = I[_I["depth"]]
        for level in range(1, int(depth.max()) + 1):
            at = np.flatnonzero(depth == level)
            up = parent[at]
            prob[at] = prob[up] * w[at]
            acc[at] = end[up] + gap[at]
            end[at] = acc[at] + rem[at]
        end_t, terminal = end, I[_I["terminal"]] > 0
        parent_end = np.where(child, end[group], -np.inf)
        # Paths end where a tree lane reaches the distance, or at a dead end.
        leaf = np.flatnonzero((parent_end < d) & ((end_t >= d) | terminal))
        owner, p_leaf = owner_t[leaf], prob[leaf]
        # Per vehicle: most probable first (ties in search order), at most max_paths, renormalised.
        order = np.lexsort((leaf, -p_leaf, owner))
        leaf, owner, p_leaf = leaf[order], owner[order], p_leaf[order]
        first = np.r_[True, owner[1:] != owner[:-1]] if len(owner) else np.zeros(0, bool)
        rank = np.arange(len(owner)) - np.maximum.accumulate(np.where(first, np.arange(len(owner)), 0))
        keep = rank < self.max_paths
        leaf, owner, p_leaf = leaf[keep], owner[keep], p_leaf[keep]
        total = np.zeros(len(dist))
        for r in range(int(rank[keep].max()) + 1 if keep.any() else 0):  # sequential sums, as sum() does
            at = rank[keep] == r
            total[owner[at]] += p_leaf[at]
        tot = total[owner]
        probability = np.where(tot > 0, p_leaf / np.where(tot > 0, tot, 1.0), 0.0)
        if (tot <= 0).any():
            n_of = np.bincount(owner, minlength=len(dist))
            probability = np.where(tot > 0, probability, 1.0 / np.maximum(n_of[owner], 1))
        # Cut the last lane at the first node at or past the distance.
        entry, acc, end, lane_last = entry[leaf], acc[leaf], end_t[leaf], last[leaf]
        reached = end >= d[leaf]
        cut = np.where(
            reached,
            _first_at_or_past(g.s, entry, lane_last, g.s[entry] + (d[leaf] - acc) - 1e-9, self._spacing[g.lane[entry]]),
            lane_last,
        )
        cut = np.minimum(cut, lane_last)
        length = acc + (g.s[cut] - g.s[entry])
        t_of = tree_of[leaf]
        off = I[_I["off"]][leaf] + (np.cumsum(flat_size) - flat_size)[t_of] + skip[t_of]
        full = I[_I["full"]][leaf] - skip[t_of]
        return PathBatch(
            owner=owner,
            probability=probability,
            length=length,
            start=off,
            count=full - (lane_last - cut),
            flat=np.concatenate([t.flat for t in sel]),
            lane_sets=[t.lanes for t in sel],
            lane_set=t_of,
            lane_item=leaf - base[t_of],
        )


def _first_at_or_past(
    s: np.ndarray, lo: np.ndarray, hi: np.ndarray, target: np.ndarray, spacing: np.ndarray
) -> np.ndarray:
    """Per row, ``lo + searchsorted(s[lo : hi + 1], target)`` (first index whose ``s`` >= target, else hi + 1).

    ``s`` increases within each range (a lane's arc lengths, ``spacing`` m apart on average): a guess
    from the spacing, then steps until ``s[i - 1] < target <= s[i]`` (exact, usually no step).
    """
    i = np.clip(
        lo - np.floor(s[lo] / spacing).astype(np.int64) + np.ceil(target / spacing).astype(np.int64), lo, hi + 1
    )
    while True:
        down = (i > lo) & (s[np.maximum(i - 1, 0)] >= target)
        up = ~down & (i <= hi) & (s[np.minimum(i, len(s) - 1)] < target)
        if not (down.any() or up.any()):
            return i
        i = i - down + up
