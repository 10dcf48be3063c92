"""A flat, vectorised view of a map's lanes for the traffic and pedestrian models.

:class:`LaneNetwork` concatenates the samples of every drivable and sidewalk lane of a
:class:`paas.maps.RoadMap` into flat arrays, so that a whole population's ``(lane, s)`` states turn
into map poses with one ``searchsorted`` (:meth:`LaneNetwork.lookup`).  It also precomputes what the
models need per lane: successors in the driving direction, desired and turn speeds, which junction
connectors conflict (geometrically: their centrelines come closer than ``conflict_distance``) and
where a vehicle on one connector has cleared another, which traffic light or sign governs a
connector, sidewalk continuity (ends within 1 m), crosswalk crossings (the long axis of each
crosswalk polygon, snapped to the sidewalks at both ends) and, for NPC lane changes, each lane's
same-direction neighbours outside junctions and its distance from the last junction.

Networks are cached per RoadMap and maps per file (:func:`load_town`), both read-only.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from paas.maps import DRIVABLE_LANE_TYPES, LaneKey, RoadMap

DRIVE = 0
SIDEWALK = 1
# Turn kind of a junction connector (heading change start -> end).
STRAIGHT, RIGHT, LEFT = 0, 1, 2
# Signal governing a connector.
NO_SIGN, STOP_SIGN, YIELD_SIGN = 0, 1, 2


@dataclass(frozen=True)
class Crossing:
    """A walkable crossing over a crosswalk: end points and the sidewalk (lane, s) each end joins."""

    id: str
    ax: float
    ay: float
    bx: float
    by: float
    lane_a: int
    s_a: float
    lane_b: int
    s_b: float


class LaneNetwork:
    """Drivable and sidewalk lanes of a RoadMap as flat arrays plus per-lane tables (see module doc)."""

    def __init__(
        self,
        roadmap: RoadMap,
        *,
        conflict_distance: float = 2.4,
        turn_lat_accel: float = 3.0,
        default_speed: float = 11.0,
    ) -> None:
        self.roadmap = roadmap
        lanes = [l for l in roadmap.lanes.values() if l.type in DRIVABLE_LANE_TYPES or l.type == "sidewalk"]
        self.lanes = lanes
        self.keys: list[LaneKey] = [l.key for l in lanes]
        self.index: dict[LaneKey, int] = {k: i for i, k in enumerate(self.keys)}
        n = len(lanes)
        self.n = n
        self.kind = np.array([SIDEWALK if l.type == "sidewalk" else DRIVE for l in lanes], dtype=np.int8)
        self.junction = [l.junction for l in lanes]
        self.in_junction = np.array([l.in_junction and l.type != "sidewalk" for l in lanes])
        self.count = np.array([len(l.x) for l in lanes], dtype=np.int64)
        self.start = np.concatenate(([0], np.cumsum(self.count)[:-1])).astype(np.int64)
        self.length = np.array([l.length for l in lanes])
        self.base = np.concatenate(([0.0], np.cumsum(self.length + 1.0)[:-1]))
        self.X = np.concatenate([l.x for l in lanes])
        self.Y = np.concatenate([l.y for l in lanes])
        self.H = np.concatenate([l.heading for l in lanes])
        self.D = np.concatenate([l.distance for l in lanes])
        self.W = np.concatenate([l.width for l in lanes])
        self.G = self.D + np.repeat(self.base, self.count)
        dh = np.zeros_like(self.H)
        dh[:-1] = (self.H[1:] - self.H[:-1] + np.pi) % (2 * np.pi) - np.pi
        dh[self.start + self.count - 1] = 0.0
        self.dH = dh
        self.last = self.start + self.count - 1
        self.lane_of_sample = np.repeat(np.arange(n), self.count)
        self.width = np.array([float(np.median(l.width)) for l in lanes])
        self._speeds(lanes, default_speed, turn_lat_accel)
        self._topology(roadmap)
        self._connectors(conflict_distance)
        self._signals(roadmap)
        self._sidewalks(roadmap)
        self._lane_change_tables()

    # --- construction -------------------------------------------------------------------------

    def _speeds(self, lanes, default_speed: float, turn_lat_accel: float) -> None:
        limit = np.full(self.n, default_speed)
        kappa = np.zeros(self.n)
        for i, l in enumerate(lanes):
            known = l.speed[~np.isnan(l.speed)]
            if len(known):
                limit[i] = float(np.median(known))
            if len(l.x) > 4 and l.length > 1.0:
                dd = np.maximum(np.diff(l.distance), 1e-6)
                k = np.abs(np.diff(np.unwrap(l.heading))) / dd
                w = min(len(k), 5)
                k = np.convolve(k, np.ones(w) / w, mode="same")
                kappa[i] = float(k.max())
        self.speed_limit = limit
        self.kappa_max = kappa
        self.turn_speed = np.where(kappa > 1e-4, np.sqrt(turn_lat_accel / np.maximum(kappa, 1e-9)), np.inf)

    def _topology(self, roadmap: RoadMap) -> None:
        g = roadmap.graph
        succ: list[list[int]] = [[] for _ in range(self.n)]
        pred: list[list[int]] = [[] for _ in range(self.n)]
        follow = nx.DiGraph()
        for a, b, data in g.edges(data=True):
            if data["kind"] != "follow" or a not in self.index or b not in self.index:
                continue
            ia, ib = self.index[a], self.index[b]
            succ[ia].append(ib)
            pred[ib].append(ia)
            follow.add_edge(ia, ib)
        self.successors = succ
        self.predecessors = pred
        looping = np.zeros(self.n, dtype=bool)
        for comp in nx.strongly_connected_components(follow):
            if len(comp) > 1:
                looping[list(comp)] = True
        self.looping = looping
        # Successors that never lead into a dead end, preferred by random routes.
        self.good_successors = [[b for b in s if looping[b]] or s for s in succ]
        self.spawnable = np.array(
            [
                self.kind[i] == DRIVE and not self.in_junction[i] and looping[i] and self.length[i] >= 8.0
                for i in range(self.n)
            ]
        )

    def _connectors(self, conflict_distance: float) -> None:
        conn = [i for i in range(self.n) if self.kind[i] == DRIVE and self.in_junction[i]]
        self.connectors = np.array(conn, dtype=np.int64)
        c_of = np.full(self.n, -1, dtype=np.int64)
        c_of[self.connectors] = np.arange(len(conn))
        self.conn_of = c_of
        turn = np.zeros(self.n, dtype=np.int8)
        for i in conn:
            l = self.lanes[i]
            dh = math.atan2(math.sin(l.heading[-1] - l.heading[0]), math.cos(l.heading[-1] - l.heading[0]))
            turn[i] = STRAIGHT if abs(dh) < 0.5 else (LEFT if dh > 0 else RIGHT)
        self.turn = turn
        nc = len(conn)
        conflict = np.zeros((nc, nc), dtype=bool)
        clear = np.zeros((nc, nc), dtype=np.float64)
        by_junction: dict[str, list[int]] = {}
        for c, i in enumerate(conn):
            by_junction.setdefault(self.junction[i], []).append(c)
        trees = {c: cKDTree(np.column_stack((self.lanes[conn[c]].x, self.lanes[conn[c]].y))) for c in range(nc)}
        for members in by_junction.values():
            for a in members:
                for b in members:
                    if a == b:
                        continue
                    lb = self.lanes[conn[b]]
                    dist, _ = trees[a].query(np.column_stack((lb.x, lb.y)), distance_upper_bound=conflict_distance)
                    near = np.isfinite(dist)
                    if near.any():
                        conflict[a, b] = True
                        clear[a, b] = float(lb.distance[np.nonzero(near)[0][-1]])
        self.conflict = conflict | conflict.T
        # clear[a, b]: distance along connector b past which b's vehicle (its rear) has left a's path.
        self.clear = clear

    def _lane_change_tables(self, horizon: float = 200.0) -> None:
        """What NPC lane changes need per lane: same-direction neighbours outside junctions (``adj[:, 0]`` left,
        ``adj[:, 1]`` right, -1 none), the first successor and predecessor, and ``from_junction``: the distance
        from the lane's start back to the nearest junction connector (inf beyond ``horizon`` m)."""
        n = self.n
        adj = np.full((n, 2), -1, dtype=np.int64)
        for i in range(n):
            if self.kind[i] != DRIVE or self.in_junction[i] or self.lanes[i].type != "driving":
                continue
            for c, side in enumerate((1, -1)):
                j = self.adjacent(i, side)
                if j is not None and not self.in_junction[j] and self.lanes[j].type == "driving":
                    adj[i, c] = j
        self.adj = adj
        self.succ0 = np.array([s[0] if s else -1 for s in self.successors] + [-1], dtype=np.int64)
        self.pred0 = np.array([p[0] if p else -1 for p in self.predecessors] + [-1], dtype=np.int64)
        fj = np.where(np.array([any(self.in_junction[p] for p in ps) for ps in self.predecessors]), 0.0, np.inf)
        for _ in range(8):  # relax along predecessor chains (short lane sections after a junction)
            nxt = fj.copy()
            for i in np.nonzero(~np.isfinite(fj) | (fj > 0))[0]:
                for p in self.predecessors[i]:
                    if not self.in_junction[p]:
                        nxt[i] = min(nxt[i], fj[p] + self.length[p])
            if np.array_equal(nxt, fj):
                break
            fj = nxt
        self.from_junction = np.where(fj <= horizon, fj, np.inf)

    def _signals(self, roadmap: RoadMap) -> None:
        sign = np.zeros(self.n, dtype=np.int8)
        for sig in roadmap.signals:
            if sig.kind not in ("stop", "yield"):
                continue
            for lane in self.governed_connectors(sig.controlled_lanes):
                if sign[lane] != STOP_SIGN:
                    sign[lane] = STOP_SIGN if sig.kind == "stop" else YIELD_SIGN
        self.sign = sign

    def governed_connectors(self, lanes) -> list[int]:
        """Connector indices a signal's controlled lanes govern (a non-junction lane: its successor connectors)."""
        out: list[int] = []
        for key in lanes:
            i = self.index.get(key)
            if i is None or self.kind[i] != DRIVE:
                continue
            if self.in_junction[i]:
                out.append(i)
            else:
                out.extend(j for j in self.successors[i] if self.in_junction[j])
        return list(dict.fromkeys(out))

    def _sidewalks(self, roadmap: RoadMap) -> None:
        sw = np.nonzero(self.kind == SIDEWALK)[0]
        self.sidewalks = sw
        self.sw_links: dict[tuple[int, int], list[tuple[int, int]]] = {}
        self.sw_crossings: dict[tuple[int, int], list[tuple[int, int]]] = {}
        self.crossings: list[Crossing] = []
        self.sw_tree = None
        if len(sw) == 0:
            return
        mask = self.kind[self.lane_of_sample] == SIDEWALK
        self.sw_samples = np.nonzero(mask)[0]
        self.sw_tree = cKDTree(np.column_stack((self.X[self.sw_samples], self.Y[self.sw_samples])))
        ends = [(int(i), e) for i in sw for e in (0, 1)]
        pts = np.array(
            [
                [self.X[self.start[i] if e == 0 else self.last[i]], self.Y[self.start[i] if e == 0 else self.last[i]]]
                for i, e in ends
            ]
        )
        tree = cKDTree(pts)
        for a, b in sorted(tree.query_pairs(1.0)):
            if ends[a][0] == ends[b][0]:
                continue
            self.sw_links.setdefault(ends[a], []).append(ends[b])
            self.sw_links.setdefault(ends[b], []).append(ends[a])
        for cw in roadmap.crosswalks:
            crossing = self._crossing(cw)
            if crossing is not None:
                self.crossings.append(crossing)
        if self.crossings:
            for ci, c in enumerate(self.crossings):
                for which, (px, py) in enumerate(((c.ax, c.ay), (c.bx, c.by))):
                    for k in tree.query_ball_point((px, py), 10.0):
                        self.sw_crossings.setdefault(ends[k], []).append((ci, which))

    def _crossing(self, cw) -> Crossing | None:
        poly = np.asarray(cw.polygon, dtype=float)
        if len(poly) > 1 and np.allclose(poly[0], poly[-1]):
            poly = poly[:-1]
        if len(poly) < 3:
            return None
        centre = poly.mean(axis=0)
        _, _, vt = np.linalg.svd(poly - centre)
        axis = vt[0]
        proj = (poly - centre) @ axis
        a = centre + axis * proj.min()
        b = centre + axis * proj.max()
        snaps = []
        for p in (a, b):
            hit = self.nearest_sidewalk(float(p[0]), float(p[1]), max_distance=5.0)
            if hit is None:
                return None
            snaps.append(hit)
        (la, sa, _), (lb, sb, _) = snaps
        return Crossing(cw.id, float(a[0]), float(a[1]), float(b[0]), float(b[1]), la, sa, lb, sb)

    # --- queries ------------------------------------------------------------------------------

    def lookup(self, lane: np.ndarray, s: np.ndarray):
        """Map pose of ``(lane, s)`` pairs: centreline x, y, heading and lane width (vectorised)."""
        s = np.minimum(np.maximum(s, 0.0), self.length[lane])
        g = self.base[lane] + s
        idx = np.searchsorted(self.G, g, side="right") - 1
        idx = np.minimum(np.maximum(idx, self.start[lane]), np.maximum(self.last[lane] - 1, self.start[lane]))
        nxt = np.minimum(idx + 1, self.last[lane])
        seg = self.D[nxt] - self.D[idx]
        f = np.where(seg > 1e-9, (s - self.D[idx]) / np.where(seg > 1e-9, seg, 1.0), 0.0)
        f = np.minimum(np.maximum(f, 0.0), 1.0)
        x = self.X[idx] + f * (self.X[nxt] - self.X[idx])
        y = self.Y[idx] + f * (self.Y[nxt] - self.Y[idx])
        h = self.H[idx] + f * self.dH[idx]
        w = self.W[idx] + f * (self.W[nxt] - self.W[idx])
        return x, y, h, w

    def pose(self, lane: int, s: float) -> tuple[float, float, float, float]:
        """Scalar :meth:`lookup`: (x, y, heading, width)."""
        x, y, h, w = self.lookup(np.array([lane]), np.array([float(s)]))
        return float(x[0]), float(y[0]), float(h[0]), float(w[0])

    def project(self, lane: int, x: float, y: float) -> tuple[float, float]:
        """Projection of (x, y) onto a lane: (s along it, signed lateral offset, left positive)."""
        i0, i1 = int(self.start[lane]), int(self.last[lane])
        if i1 == i0:
            return 0.0, 0.0
        px, py = self.X[i0 : i1 + 1], self.Y[i0 : i1 + 1]
        k = int(np.argmin((px - x) ** 2 + (py - y) ** 2))
        best = None
        for j in (k - 1, k):
            if j < 0 or j >= len(px) - 1:
                continue
            dx, dy = px[j + 1] - px[j], py[j + 1] - py[j]
            seg2 = dx * dx + dy * dy
            f = 0.0 if seg2 <= 0 else min(1.0, max(0.0, ((x - px[j]) * dx + (y - py[j]) * dy) / seg2))
            qx, qy = px[j] + f * dx, py[j] + f * dy
            d2 = (x - qx) ** 2 + (y - qy) ** 2
            if best is None or d2 < best[0]:
                seg = math.sqrt(seg2)
                lat = (dx * (y - qy) - dy * (x - qx)) / seg if seg > 0 else 0.0
                best = (d2, float(self.D[i0 + j] + f * (self.D[i0 + j + 1] - self.D[i0 + j])), lat)
        assert best is not None
        return best[1], float(best[2])

    def nearest_sidewalk(self, x: float, y: float, *, max_distance: float = math.inf):
        """Nearest sidewalk point to (x, y): (lane, s, distance), or None when none within ``max_distance``."""
        if self.sw_tree is None:
            return None
        d, k = self.sw_tree.query((x, y))
        if not np.isfinite(d) or d > max_distance:
            return None
        lane = int(self.lane_of_sample[self.sw_samples[k]])
        s, _ = self.project(lane, x, y)
        return lane, s, float(d)

    def lane_key(self, lane: int) -> str:
        """Wire form 'road:section:lane' of a lane index."""
        return self.keys[lane].name

    def adjacent(self, lane: int, side: int) -> int | None:
        """The parallel same-direction driving lane to the left (side=+1) or right (-1), or None."""
        key = self.keys[lane]
        fwd = self.lanes[lane].forward
        # Lane ids grow with t; a driver's left is +t on lanes driven along s, -t against it.
        target = key.lane + (side if fwd else -side)
        if target == 0 or (key.lane > 0) != (target > 0):
            return None
        j = self.index.get(LaneKey(key.road, key.section, target))
        if j is None or self.kind[j] != DRIVE or self.lanes[j].forward != fwd:
            return None
        return j


_NETWORKS: dict[int, LaneNetwork] = {}


def network_for(roadmap: RoadMap) -> LaneNetwork:
    """The LaneNetwork of a RoadMap, built once per RoadMap object."""
    key = id(roadmap)
    net = _NETWORKS.get(key)
    if net is None or net.roadmap is not roadmap:
        net = LaneNetwork(roadmap)
        _NETWORKS[key] = net
        weakref.finalize(roadmap, _NETWORKS.pop, key, None)
    return net
