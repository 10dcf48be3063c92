"""Dense lane graph for prediction (paper Section III-D): nodes every ``step`` m along every drivable lane.

Node ``i`` has a position ``x[i], y[i]``, a driving-direction ``heading[i]``, the index
``lane[i]`` into ``lane_keys`` and ``s[i]``, its arc length from the lane's entry.  Edges go
node to node along each lane and from a lane's last node to the first node of every
successor in the map's lane graph (:mod:`paas.maps.graph`, junction connectors included).
Optional lane-change edges (``lane_change_cost`` not None) join each node to the node
``lane_change_length`` m ahead on an adjacent same-direction lane, weighted by that cost.
Always built: the lateral neighbours ``left[i]`` / ``right[i]``, the node nearest to ``i`` on
the adjacent same-direction *driving* lane of the same road section to the driver's left / right
(-1: none; never on or to junction lanes, as the simulator's lane changes), used by the
lane-change hypotheses (:mod:`~services.prediction.lane_change`); ``lane_left`` / ``lane_right``
are the same per lane.

The graph is kept as flat numpy arrays (CSR adjacency) for speed; :meth:`DenseLaneGraph.to_networkx`
gives the equivalent ``networkx.DiGraph``.  :func:`build_dense_graph` caches the arrays in a
``.npz`` file (no pickle) under ``$PAAS_CACHE_DIR`` (default ``~/.cache/paas/prediction``), keyed
by a hash of the map file text (``map_text``; without it, the sampled lane geometry) and
the build options.
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import networkx as nx
import numpy as np

from paas.maps import DRIVABLE_LANE_TYPES, LaneKey, RoadMap

log = logging.getLogger(__name__)

CACHE_VERSION = 2
FOLLOW, LANE_CHANGE = 0, 1
_ARRAYS = (
    "x",
    "y",
    "heading",
    "lane",
    "s",
    "edge_src",
    "edge_dst",
    "edge_weight",
    "edge_kind",
    "lane_first",
    "left",
    "right",
)


def default_cache_dir() -> Path:
    """``$PAAS_CACHE_DIR`` or ``~/.cache/paas/prediction``."""
    env = os.environ.get("PAAS_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "paas" / "prediction"


@dataclass(eq=False)
class DenseLaneGraph:
    """Dense lane graph as arrays; nodes of one lane are contiguous, in driving order."""

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    lane: np.ndarray
    s: np.ndarray
    edge_src: np.ndarray
    edge_dst: np.ndarray
    edge_weight: np.ndarray
    edge_kind: np.ndarray
    lane_first: np.ndarray  # first node of each lane; lane_first[-1] == number of nodes
    left: np.ndarray  # nearest node on the same-direction driving lane to the left, -1: none
    right: np.ndarray  # the same to the right
    lane_keys: list[LaneKey]
    step: float
    from_cache: bool = False
    _csr: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return len(self.x)

    @property
    def n_edges(self) -> int:
        """Number of edges."""
        return len(self.edge_src)

    def lane_index(self, key: LaneKey) -> int:
        """Index of a lane in ``lane_keys``."""
        return self._key_index[key]

    def __post_init__(self) -> None:
        self._key_index = {k: i for i, k in enumerate(self.lane_keys)}
        order = np.argsort(self.edge_src, kind="stable")
        self._order = order
        self._indptr = np.searchsorted(self.edge_src[order], np.arange(self.n_nodes + 1))
        self.lane_last = self.lane_first[1:] - 1
        self.lane_length = self.s[self.lane_last]
        # Lane-level lateral neighbours (-1: none), from the node-level ones.
        self.lane_left = np.full(len(self.lane_keys), -1, np.int64)
        self.lane_right = np.full(len(self.lane_keys), -1, np.int64)
        for side, out in ((self.left, self.lane_left), (self.right, self.lane_right)):
            has = side >= 0
            out[self.lane[has]] = self.lane[side[has]]
        # Successor lanes of each lane (follow edges out of its last node), as Python lists for the BFS.
        follow = self.edge_kind == FOLLOW
        cross = follow & (self.lane[self.edge_src] != self.lane[self.edge_dst])
        self.lane_successors: list[list[int]] = [[] for _ in self.lane_keys]
        for src, dst in zip(self.lane[self.edge_src[cross]], self.lane[self.edge_dst[cross]], strict=True):
            self.lane_successors[int(src)].append(int(dst))

    def out_edges(self, node: int) -> np.ndarray:
        """Edge indices leaving ``node``."""
        return self._order[self._indptr[node] : self._indptr[node + 1]]

    def to_networkx(self) -> nx.DiGraph:
        """The graph as a ``networkx.DiGraph`` (node attrs x, y, heading, lane, s; edge attrs weight, kind)."""
        g = nx.DiGraph(step=self.step)
        g.add_nodes_from(
            (i, {"x": float(x), "y": float(y), "heading": float(h), "lane": self.lane_keys[int(li)], "s": float(s)})
            for i, (x, y, h, li, s) in enumerate(zip(self.x, self.y, self.heading, self.lane, self.s, strict=True))
        )
        kinds = ("follow", "lane_change")
        g.add_edges_from(
            (int(a), int(b), {"weight": float(w), "kind": kinds[int(k)]})
            for a, b, w, k in zip(self.edge_src, self.edge_dst, self.edge_weight, self.edge_kind, strict=True)
        )
        return g

    def equals(self, other: DenseLaneGraph) -> bool:
        """Same arrays, lane keys and step."""
        return (
            self.step == other.step
            and self.lane_keys == other.lane_keys
            and all(np.array_equal(getattr(self, n), getattr(other, n)) for n in _ARRAYS)
        )


def _build(
    road_map: RoadMap, step: float, types: frozenset[str], lane_change_cost: float | None, lane_change_length: float
) -> DenseLaneGraph:
    lanes = [l for l in road_map.lanes.values() if l.type in types and l.key in road_map.graph]
    keys = [l.key for l in lanes]
    xs, ys, hs, ss, ls, first = [], [], [], [], [], [0]
    for i, lane in enumerate(lanes):
        n = max(2, int(np.ceil(lane.length / step - 1e-9)) + 1)
        s = np.linspace(0.0, lane.length, n)
        xs.append(np.interp(s, lane.distance, lane.x))
        ys.append(np.interp(s, lane.distance, lane.y))
        hs.append(np.interp(s, lane.distance, np.unwrap(lane.heading)))
        ss.append(s)
        ls.append(np.full(n, i, dtype=np.int32))
        first.append(first[-1] + n)
    x, y, s = np.concatenate(xs), np.concatenate(ys), np.concatenate(ss)
    heading = np.angle(np.exp(1j * np.concatenate(hs)))
    lane_of = np.concatenate(ls)
    lane_first = np.asarray(first, dtype=np.int64)
    # Along-lane edges: every node but each lane's last.
    is_last = np.zeros(len(x), dtype=bool)
    is_last[lane_first[1:] - 1] = True
    src = [np.flatnonzero(~is_last)]
    dst = [src[0] + 1]
    weight = [np.hypot(x[dst[0]] - x[src[0]], y[dst[0]] - y[src[0]])]
    kind = [np.full(len(src[0]), FOLLOW, dtype=np.int8)]
    # Lane-graph successors (junction connectors included): last node -> successor's first node.
    index = {k: i for i, k in enumerate(keys)}
    a, b = [], []
    for k, i in index.items():
        for succ, data in road_map.graph.succ[k].items():
            if data.get("kind") == "follow" and succ in index:
                a.append(lane_first[i + 1] - 1)
                b.append(lane_first[index[succ]])
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    src.append(a)
    dst.append(b)
    weight.append(np.hypot(x[b] - x[a], y[b] - y[a]))
    kind.append(np.full(len(a), FOLLOW, dtype=np.int8))
    if lane_change_cost is not None:
        a, b = [], []
        for k, i in index.items():
            for succ, data in road_map.graph.succ[k].items():
                if data.get("kind") != "lane_change" or succ not in index:
                    continue
                j = index[succ]
                n0, n1 = lane_first[i], lane_first[i + 1]
                m0, m1 = lane_first[j], lane_first[j + 1]
                target = s[n0:n1] + lane_change_length
                ok = target <= s[m1 - 1]
                nodes = np.arange(n0, n1)[ok]
                a.append(nodes)
                b.append(m0 + np.searchsorted(s[m0:m1], target[ok]))
        if a:
            a, b = np.concatenate(a), np.concatenate(b)
            src.append(a)
            dst.append(b)
            weight.append(np.full(len(a), float(lane_change_cost)))
            kind.append(np.full(len(a), LANE_CHANGE, dtype=np.int8))
    left, right = _lateral_neighbours(road_map, keys, x, y, heading, lane_first, step)
    return DenseLaneGraph(
        x=x,
        y=y,
        heading=heading,
        lane=lane_of,
        s=s,
        left=left,
        right=right,
        edge_src=np.concatenate(src).astype(np.int64),
        edge_dst=np.concatenate(dst).astype(np.int64),
        edge_weight=np.concatenate(weight),
        edge_kind=np.concatenate(kind),
        lane_first=lane_first,
        lane_keys=keys,
        step=step,
    )


def _lateral_neighbours(
    road_map: RoadMap,
    keys: list[LaneKey],
    x: np.ndarray,
    y: np.ndarray,
    heading: np.ndarray,
    lane_first: np.ndarray,
    step: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per node, the nearest node on the adjacent same-direction driving lane to its left / right (-1: none).

    Adjacent = lane id +-1 of the same road section (OpenDRIVE ids never cross 0 within a side),
    same driving direction, both of type ``driving`` and outside junctions.  The side comes from
    the geometry (sign of the offset along the node's left normal); a neighbour node further than
    ``step`` m along the lane (past the end of the shorter lane) does not count.
    """
    n = len(x)
    left, right = np.full(n, -1, np.int64), np.full(n, -1, np.int64)
    index = {k: i for i, k in enumerate(keys)}
    lanes = road_map.lanes
    for i, key in enumerate(keys):
        lane = lanes[key]
        if lane.type != "driving" or lane.in_junction:
            continue
        for other in (key.lane - 1, key.lane + 1):
            if other == 0 or (other > 0) != (key.lane > 0):
                continue
            okey = LaneKey(key.road, key.section, other)
            j = index.get(okey)
            if j is None:
                continue
            olane = lanes[okey]
            if olane.type != "driving" or olane.forward != lane.forward or olane.in_junction:
                continue
            a0, a1, b0, b1 = lane_first[i], lane_first[i + 1], lane_first[j], lane_first[j + 1]
            dx = x[b0:b1][None, :] - x[a0:a1][:, None]
            dy = y[b0:b1][None, :] - y[a0:a1][:, None]
            near = np.argmin(dx * dx + dy * dy, axis=1)
            rows = np.arange(a1 - a0)
            ddx, ddy = dx[rows, near], dy[rows, near]
            h = heading[a0:a1]
            along = np.cos(h) * ddx + np.sin(h) * ddy
            lateral = -np.sin(h) * ddx + np.cos(h) * ddy
            ok = (np.abs(along) <= step) & (np.abs(lateral) > 0.5)
            to_left = ok & (lateral > 0)
            to_right = ok & (lateral < 0)
            left[a0:a1][to_left] = b0 + near[to_left]
            right[a0:a1][to_right] = b0 + near[to_right]
    return left, right


def map_digest(road_map: RoadMap, map_text: str | None = None) -> str:
    """SHA-256 of the map file text when given, else of the sampled lane geometry (keys, x, y)."""
    h = hashlib.sha256()
    if map_text is not None:
        h.update(b"text:" + map_text.encode())
        return h.hexdigest()
    for key, lane in road_map.lanes.items():
        h.update(key.name.encode())
        h.update(np.ascontiguousarray(lane.x).tobytes())
        h.update(np.ascontiguousarray(lane.y).tobytes())
    return h.hexdigest()


def build_dense_graph(
    road_map: RoadMap,
    step: float = 1.0,
    *,
    map_text: str | None = None,
    types: frozenset[str] = DRIVABLE_LANE_TYPES,
    lane_change_cost: float | None = None,
    lane_change_length: float = 10.0,
    cache_dir: str | Path | None = None,
    use_cache: bool = True,
) -> DenseLaneGraph:
    """Build (or load from the cache) the dense lane graph of ``road_map``.

    The cache key hashes the map text (``map_text``, else the lane geometry), ``step``, ``types`` and the lane-change options.  A corrupt or unwritable
    cache is ignored (logged) and the graph is rebuilt.
    """
    if not step > 0:
        raise ValueError("step must be positive")
    opts = f"v{CACHE_VERSION}|{step!r}|{sorted(types)}|{lane_change_cost!r}|{lane_change_length!r}"
    key = hashlib.sha256((map_digest(road_map, map_text) + opts).encode()).hexdigest()[:32]
    path = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    file = path / f"dense_{key}.npz"
    if use_cache and file.is_file():
        try:
            with np.load(file, allow_pickle=False) as data:
                arrays = {n: data[n] for n in _ARRAYS}
                roads, sections, ids = data["key_road"], data["key_section"], data["key_lane"]
            keys = [LaneKey(str(r), int(s), int(i)) for r, s, i in zip(roads, sections, ids, strict=True)]
            return DenseLaneGraph(**arrays, lane_keys=keys, step=step, from_cache=True)
        except Exception as exc:  # a damaged cache must never stop the service
            log.warning("ignoring unreadable prediction cache %s: %s", file, exc)
    graph = _build(road_map, step, types, lane_change_cost, lane_change_length)
    if use_cache:
        try:
            path.mkdir(parents=True, exist_ok=True)
            tmp = file.with_suffix(f".{os.getpid()}.tmp.npz")
            np.savez(
                tmp,
                **{n: getattr(graph, n) for n in _ARRAYS},
                key_road=np.array([k.road for k in graph.lane_keys], dtype=str),
                key_section=np.array([k.section for k in graph.lane_keys], dtype=np.int64),
                key_lane=np.array([k.lane for k in graph.lane_keys], dtype=np.int64),
            )
            os.replace(tmp, file)
        except OSError as exc:
            log.warning("cannot write prediction cache %s: %s", file, exc)
    return graph
