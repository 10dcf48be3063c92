"""Per-actor trajectory hypotheses from ground truth (paper Section III-D, "Trajectory Prediction").

:class:`Predictor` turns a :class:`schemas.session.GroundTruth` into
``{actor_id: [schemas.planner.Prediction, ...]}`` (sample 0 = the actor's pose at the frame's
stamp, one sample every ``dt`` up to ``horizon``):

* **vehicles** on the map: heading-aware node match (:mod:`~services.prediction.matching`), BFS
  branch paths of the distance travelled at constant clipped acceleration plus ``margin``
  (:mod:`~services.prediction.paths`), one pure-pursuit rollout per path
  (:mod:`~services.prediction.rollout`), probabilities as documented in ``paths``;
* **stopped vehicles** (v < ``stop_speed``): a stationary hypothesis (1 - ``start_probability``)
  and a "may start" one (``start_probability``, below the planner's hard threshold so a standing car never blocks a gap on its own, accelerating at ``start_accel``) along the most
  probable path;
* **crawling vehicles** (below ``crawl_ratio`` x the lane limit): the most probable path twice, once
  keeping the current speed (``hold_probability`` of that path's share) and once moving off;
* **vehicles approaching a junction** that could still stop comfortably before its connector: the
  most probable path also once stopping at the connector's entry (``yield_probability`` of its share:
  giving way under rules and traffic the model does not see);
* **vehicles changing lanes**: with lateral evidence towards an adjacent same-direction lane (offset
  and heading relative to the lane, :mod:`~services.prediction.lane_change`), also the target lane's
  paths, joined smoothly from the vehicle's lateral position, with the calibrated logistic
  probability ``p`` (the keep-lane hypotheses share ``1 - p``); vehicles without that evidence are
  predicted exactly as without the model (``lane_change=None``);
* **off-map vehicles** (no node match), **pedestrians** and **cyclists**: constant velocity;
  ``static`` actors: stationary;
* unknown kinds and non-finite states are skipped with a logged warning.

Nothing raises on bad input; ``stats`` counts what happened in the last call (``totals``: all calls);
``last_lane_changes`` lists the vehicles of the last call offered a lane change (side, probability,
evidence ``rate`` / ``offset`` and the indices of their lane-change hypotheses).

Latency (issue #4): a frame is one batch, without per-vehicle Python work: one grid query matches
every vehicle, :class:`~services.prediction.paths.PathSearch` answers all the path searches from
cached per-lane search trees, the hypotheses (hold / yield duplicates, stopped vehicles) are built
with index arrays, and IDM and pure pursuit run once over all hypotheses.  The predictions are
those of the per-vehicle implementation it replaced, bit for bit (tests/unit/prediction/test_equivalence.py);
``last_paths`` builds its :class:`BranchPath` lists only when read.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Mapping

import numpy as np

from paas.maps import DRIVABLE_LANE_TYPES, LaneKey, RoadMap
from schemas.planner import MAX_HYPOTHESES, Prediction
from schemas.session import Actor, GroundTruth
from services.prediction import lane_change as lc
from services.prediction import longitudinal as lon
from services.prediction.graph import DenseLaneGraph, build_dense_graph
from services.prediction.matching import NodeMatcher
from services.prediction.paths import BranchPath, PathBatch, PathSearch, branch_paths
from services.prediction.rollout import constant_velocity, padded_flat, pure_pursuit, travelled, travelled_many

log = logging.getLogger(__name__)


class Predictor:
    """Map-based prediction of the actors of a ground-truth frame."""

    def __init__(
        self,
        road_map: RoadMap,
        *,
        graph: DenseLaneGraph | None = None,
        step: float = 1.0,
        cache_dir: str | None = None,
        use_cache: bool = True,
        map_text: str | None = None,
        lane_change_cost: float | None = None,
        max_match_distance: float = 5.0,
        margin: float = 10.0,
        turn_weighting: bool = True,
        stop_speed: float = 0.3,
        start_probability: float = 0.05,
        hold_probability: float = 0.3,
        yield_probability: float = 0.35,
        start_accel: float = 1.0,
        max_hypotheses: int = MAX_HYPOTHESES,
        interaction: bool = True,
        idm: lon.IdmParams | None = None,
        default_speed_limit: float = 11.0,
        lane_change: lc.LaneChangeModel | None = lc.LaneChangeModel(),  # noqa: B008 (frozen dataclass)
    ) -> None:
        self.graph = graph or build_dense_graph(
            road_map,
            step,
            map_text=map_text,
            cache_dir=cache_dir,
            use_cache=use_cache,
            lane_change_cost=lane_change_cost,
        )
        self.matcher = NodeMatcher(self.graph, max_distance=max_match_distance)
        self.margin = margin
        self.turn_weighting = turn_weighting
        self.stop_speed = stop_speed
        self.start_probability = start_probability
        self.hold_probability = hold_probability
        self.yield_probability = yield_probability
        self.start_accel = start_accel
        self.max_hypotheses = max_hypotheses
        self.interaction = interaction
        self.idm = idm or lon.IdmParams()
        self.lane_change = lane_change
        self.last_lane_changes: dict[str, dict] = {}
        g = self.graph
        limits = {}
        for lane in road_map.lanes_of_type(DRIVABLE_LANE_TYPES):
            known = lane.speed[np.isfinite(lane.speed)]
            limits[lane.key] = float(np.median(known)) if len(known) else math.nan
        lane_limit = np.array([limits.get(k, math.nan) for k in g.lane_keys], float)
        lane_limit = np.where(np.isfinite(lane_limit) & (lane_limit > 0), lane_limit, default_speed_limit)
        self.node_limit = lane_limit[g.lane] if g.n_nodes else np.zeros(0)
        kappa = lon.lane_curvatures(g.heading, g.s, g.lane, len(g.lane_keys)) if g.n_nodes else np.zeros(0)
        self.node_curve_speed = lon.curve_speeds(kappa, self.idm.a_lat)[g.lane] if g.n_nodes else np.zeros(0)
        self._lane_nodes_cache: dict[str, int | None] = {}
        self.stop_sign_nodes = self._stop_sign_nodes(road_map)
        in_junction = {lane.key: lane.in_junction for lane in road_map.lanes_of_type(DRIVABLE_LANE_TYPES)}
        self.junction_entry_nodes = np.zeros(g.n_nodes, bool)
        for li, key in enumerate(g.lane_keys):
            if in_junction.get(key):
                self.junction_entry_nodes[int(g.lane_first[li])] = True
        self.stats: Counter[str] = Counter()
        self.totals: Counter[str] = Counter()
        self.last_paths: Mapping[str, list[BranchPath]] = {}
        self.search = PathSearch(self.graph, turn_weighting=turn_weighting, max_paths=max_hypotheses)

    def paths_for(self, node: int, v: float, a: float, horizon: float) -> list[BranchPath]:
        """Branch paths from ``node`` for a vehicle at speed ``v``, acceleration ``a``."""
        d = travelled(v, a, horizon) + self.margin
        return branch_paths(
            self.graph,
            node,
            d,
            speed=v,
            turn_weighting=self.turn_weighting,
            max_paths=self.max_hypotheses,
        )

    def predict(self, gt: GroundTruth, horizon: float = 5.0, dt: float = 0.1) -> dict[str, list[Prediction]]:
        """Hypotheses for every actor of ``gt`` that can be predicted (never raises on bad actors)."""
        self.stats = Counter()
        self.last_paths = {}
        self.last_lane_changes = {}
        out: dict[str, list[Prediction]] = {}
        if not (math.isfinite(horizon) and math.isfinite(dt) and dt > 0 and horizon >= 0):
            self.stats["bad_request"] += 1
            log.warning("prediction skipped: bad horizon %r or dt %r", horizon, dt)
            self.totals.update(self.stats)
            return out
        n = round(horizon / dt)
        vehicles: list[Actor] = []
        cv: list[Actor] = []
        actors = gt.actors
        try:  # one conversion for the whole frame; the per-actor check only when some field is not a number
            state = np.array([(q.x, q.y, q.yaw, q.v, q.a) for q in actors], float).reshape(-1, 5)
            finite = np.isfinite(state).all(axis=1).tolist()
        except (TypeError, ValueError):
            finite = [_finite_state(q) for q in actors]
        for actor, ok in zip(actors, finite, strict=True):
            if not ok:
                self.stats["skipped_nan"] += 1
                continue
            if actor.kind == "vehicle":
                vehicles.append(actor)
            elif actor.kind in ("pedestrian", "cyclist"):
                self.stats[actor.kind] += 1
                cv.append(actor)
            elif actor.kind == "static":
                self.stats["static"] += 1
                out[actor.id] = [self._still(actor, n, dt)]
            else:
                self.stats["skipped_kind"] += 1
        self._vehicles(vehicles, cv, out, horizon, n, dt, gt)
        if cv:
            xs, ys, yaws = constant_velocity(
                np.array([q.x for q in cv]),
                np.array([q.y for q in cv]),
                np.array([q.yaw for q in cv]),
                np.array([max(q.v, 0.0) for q in cv]),
                n,
                dt,
            )
            for actor, x, y, yaw in zip(cv, xs.tolist(), ys.tolist(), yaws.tolist(), strict=True):
                out[actor.id] = [Prediction(probability=1.0, dt=dt, x=x, y=y, yaw=yaw)]
        skipped = self.stats["skipped_nan"] + self.stats["skipped_kind"]
        if skipped:
            log.warning(
                "prediction skipped %d actors (%d non-finite, %d unknown kind)",
                skipped,
                self.stats["skipped_nan"],
                self.stats["skipped_kind"],
            )
        self.stats["hypotheses"] = sum(len(v) for v in out.values())
        self.totals.update(self.stats)
        return out

    @staticmethod
    def _still(actor: Actor, n: int, dt: float, p: float = 1.0) -> Prediction:
        return Prediction(probability=p, dt=dt, x=[actor.x] * (n + 1), y=[actor.y] * (n + 1), yaw=[actor.yaw] * (n + 1))

    def _stop_node(self, lane: str, x: float, y: float) -> int | None:
        """The node of controlled lane ``'road:section:lane'`` nearest to its stop-line point (None: unknown lane)."""
        key = f"{lane}@{x:.2f},{y:.2f}"
        if key not in self._lane_nodes_cache:
            node = None
            try:
                road, section, lane_id = lane.split(":")
                li = self.graph.lane_index(LaneKey(road, int(section), int(lane_id)))
            except (ValueError, KeyError):
                li = None
            if li is not None:
                a, b = int(self.graph.lane_first[li]), int(self.graph.lane_last[li]) + 1
                node = a + int(np.argmin((self.graph.x[a:b] - x) ** 2 + (self.graph.y[a:b] - y) ** 2))
            self._lane_nodes_cache[key] = node
        return self._lane_nodes_cache[key]

    def _stop_sign_nodes(self, road_map: RoadMap) -> np.ndarray:
        """Per node, True at the entry of each junction connector a stop sign governs (from the map)."""
        g = self.graph
        flags = np.zeros(g.n_nodes, bool)
        in_junction = {lane.key: lane.in_junction for lane in road_map.lanes_of_type(DRIVABLE_LANE_TYPES)}
        for sig in getattr(road_map, "signals", ()):
            if sig.kind != "stop":
                continue
            for key in sig.controlled_lanes:
                try:
                    li = g.lane_index(key)
                except KeyError:
                    continue
                governed = (
                    [li]
                    if in_junction.get(key)
                    else [j for j in g.lane_successors[li] if in_junction.get(g.lane_keys[j])]
                )
                for j in governed:
                    flags[int(g.lane_first[j])] = True
        return flags

    def _stop_flags(self, gt: GroundTruth) -> np.ndarray:
        """Per node: 0, or 1 = stop line of a red light, 2 = of a yellow light, 3 = of a stop sign."""
        flags = np.where(self.stop_sign_nodes, 3, 0).astype(np.int8)
        for light in gt.traffic_lights:
            code = {"red": 1, "yellow": 2}.get(str(light.state))
            if code is None:
                continue
            for lane, x, y in zip(light.lanes, light.stop_x, light.stop_y, strict=False):
                node = self._stop_node(lane, float(x), float(y))
                if node is not None:
                    flags[node] = code
        return flags

    def _entry_ahead(self, nodes: np.ndarray, v: float, length: float) -> bool:
        """Whether the path enters a junction connector ahead where the vehicle could still stop comfortably."""
        hit = np.flatnonzero(self.junction_entry_nodes[nodes[1:]])
        if not len(hit):
            return False
        gap = (hit[0] + 1) * self.graph.step - 0.5 * length - self.idm.s0_stop
        return gap > 0.5 and v * v / (2.0 * gap) <= self.idm.b

    def _speeds(self, N, valid, S, me, occ, users, v, a, length, flags, starting, holding, yielding) -> np.ndarray:
        """(H, n + 1) IDM speed profiles of the hypotheses (paths N, arc lengths S; see longitudinal).

        ``starting`` (H,) marks the "may start" hypotheses of stopped vehicles: they ignore stop lines
        (the light may turn green) and their leader, if standing, moves off at ``start_accel`` too (any
        other leader keeps its observed acceleration, ``IdmParams.leader_accel``);
        ``holding`` (H,) marks the "keeps crawling" hypotheses: their desired speed is the current one;
        ``yielding`` (H,) the "gives way" ones: they stop at the entry of the next junction connector.
        """
        p, H = self.idm, len(N)
        rows = np.arange(H)
        occupant = np.where(valid, occ[N], -1)
        j = lon.first_hit((occupant >= 0) & (occupant != me[:, None]))
        who = occupant[rows, np.maximum(j, 0)]
        u_v, u_len, u_a = users
        lead_gap = np.where(j > 0, S[rows, np.maximum(j, 0)] - 0.5 * (length + u_len[who]), np.inf)
        lead_v = np.where(j > 0, u_v[who], 0.0)
        light = np.where(valid, flags[N], 0)
        js = lon.first_hit(light > 0)
        stop_gap = np.where(js > 0, S[rows, np.maximum(js, 0)] - 0.5 * length, np.inf)
        need = v * v / (2.0 * np.maximum(stop_gap - p.s0_stop, 0.1))
        kind = light[rows, np.maximum(js, 0)]
        # Red: stop if still possible; yellow: if comfortable; stop sign: always, unless already at the line
        # (having stopped, it is moving off).
        obey = np.where(kind == 1, need <= p.hard_decel, np.where(kind == 2, need <= p.b, stop_gap > p.at_line))
        stop_gap = np.where(obey & ~starting, stop_gap, np.inf)
        # The leader keeps its observed acceleration (up to LEAD_V_MAX, or to a stop; p.leader_accel);
        # a standing one in front of a "may start" hypothesis moves off at start_accel.
        observed = np.where(j > 0, u_a[who], 0.0) if p.leader_accel else np.zeros(H)
        lead_a = np.where(starting & (lead_v < self.stop_speed), self.start_accel, observed)
        je = lon.first_hit(valid & self.junction_entry_nodes[N])
        entry_gap = np.where(je > 0, S[rows, np.maximum(je, 0)] - 0.5 * length, np.inf)
        stop_gap = np.where(yielding, np.minimum(stop_gap, entry_gap), stop_gap)
        limit = self.node_limit[N[:, 0]]
        cruise = np.where(starting, p.speed_factor * limit, lon.cruise_speeds(v, a, limit, p))
        # On a bend driven at its curve speed, the observed speed says nothing of the cruise speed after it.
        curve_bound = self.node_curve_speed[N[:, 0]] <= 1.15 * v + 0.5
        cruise = np.where(curve_bound, np.maximum(cruise, p.speed_factor * limit), cruise)
        cruise = np.where(holding, np.maximum(v, 0.5), cruise)
        vt = np.minimum(cruise[:, None], self.node_curve_speed[N])
        S = np.where(valid, S, np.inf)
        # IDM is integrated at twice the output step (its dynamics are slow next to 0.2 s), then
        # interpolated back: half the per-step numpy calls.
        n, dt = self._n, self._dt
        coarse = (n + 1) // 2
        speeds, _ = lon.idm_profiles(
            S, vt, v, lead_gap, lead_v, stop_gap, coarse, 2 * dt, p, a0=np.where(starting, np.nan, a), lead_a=lead_a
        )
        t_out, t_in = dt * np.arange(n + 1), 2 * dt * np.arange(coarse + 1)
        frac = np.interp(t_out, t_in, np.arange(coarse + 1))
        lo = np.minimum(frac.astype(int), coarse - 1) if coarse else np.zeros(n + 1, int)
        w = frac - lo
        return speeds[:, lo] * (1.0 - w) + speeds[:, np.minimum(lo + 1, coarse)] * w

    def _vehicles(
        self,
        vehicles: list[Actor],
        cv: list[Actor],
        out: dict[str, list[Prediction]],
        horizon: float,
        n: int,
        dt: float,
        gt: GroundTruth | None = None,
    ) -> None:
        """Hypotheses of every vehicle, as one batch: paths, then IDM speeds, then pure pursuit (all vectorised)."""
        if not vehicles:
            return
        self.stats["vehicle"] += len(vehicles)
        ego = gt.ego if gt is not None else None
        users: list = [*vehicles, ego] if ego is not None else vehicles
        state = np.array([(q.x, q.y, q.yaw, q.v, q.length) for q in users], float)
        acc = np.array([q.a for q in vehicles], float)
        u_a = np.array([q.a for q in users], float)
        u_a = np.where(np.isfinite(u_a), u_a, 0.0)  # the ego's is not checked like the actors'.
        matched = self.matcher.match_indices(state[:, 0], state[:, 1], state[:, 2])
        nodes = matched[: len(vehicles)]
        g = self.graph
        # Road users by node, for the leaders of the interaction model (index = position in users; the
        # last user on a node wins).
        occ = np.full(g.n_nodes, -1, np.int64)
        on_map = np.flatnonzero(matched >= 0)
        np.maximum.at(occ, matched[on_map], on_map)
        u_v, u_len = np.maximum(state[:, 3], 0.0), state[:, 4]
        ks = np.flatnonzero(nodes >= 0)  # the vehicles on the map, in order
        for k in np.flatnonzero(nodes < 0).tolist():
            self.stats["off_map"] += 1
            cv.append(vehicles[k])
        if not len(ks):
            return
        node = nodes[ks]
        v = u_v[ks]
        stopped = v < self.stop_speed
        a = np.where(stopped, np.maximum(acc[ks], self.start_accel), acc[ks])
        dist = travelled_many(v, np.maximum(a, 0.0) if self.interaction else a, horizon) + self.margin
        cand = None
        if self.lane_change is not None:
            sk = state[ks]
            cand = lc.candidates(self.lane_change, g, node, sk[:, 0], sk[:, 1], sk[:, 2], v)
        if cand is not None and len(cand[0]):
            # One search for the keep-lane paths and the target lanes' (searches are independent per start).
            rows, target = cand[0], cand[2]
            both = self.search.batch(np.r_[node, target], np.r_[dist, dist[rows]], np.r_[v, v[rows]])
            batch, lc_path, lc_geom = self._lane_changes(both, len(ks), cand, v)
        else:
            batch = self.search.batch(node, dist, v)
            lc_path, lc_geom = np.zeros(len(batch.owner), bool), None
        self.last_paths = _LazyPaths(batch, [vehicles[k].id for k in ks.tolist()])
        # Hypotheses per vehicle: its paths; a stopped one only the first ("may start"), a crawling one
        # also "keeps crawling" on its first path, one approaching a junction also "gives way" there.
        n_paths = np.bincount(batch.owner, minlength=len(ks))
        first = np.cumsum(n_paths) - n_paths
        room = self.interaction & (n_paths > 0) & (n_paths < self.max_hypotheses)
        crawling = ~stopped & (v < self.idm.crawl_ratio * self.node_limit[node])
        hold = room & crawling
        may_yield = room & ~stopped & ~crawling
        if may_yield.any():
            may_yield[may_yield] = self._entry_ahead_many(batch, first[may_yield], v[may_yield], u_len[ks[may_yield]])
        dup = hold | may_yield
        for key, flag in (("stopped", stopped), ("crawling", hold), ("may_yield", may_yield)):
            if flag.any():
                self.stats[key] += int(flag.sum())
        count = np.where(stopped, 1, n_paths + dup)
        owner = np.repeat(np.arange(len(ks)), count)
        q = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
        dup_h = dup[owner]
        path = first[owner] + np.where(dup_h, np.maximum(q - 1, 0), q)
        p0 = batch.probability[first]
        p_dup = np.where(hold, self.hold_probability, self.yield_probability) * p0
        probs = batch.probability[path]
        probs = np.where(dup_h & (q == 0), p_dup[owner], np.where(dup_h & (q == 1), (p0 - p_dup)[owner], probs))
        starting = stopped[owner]
        probs = np.where(starting, self.start_probability, probs)
        holding = hold[owner] & (q == 0)
        yielding = may_yield[owner] & (q == 0)
        ids = [vehicles[k].id for k in ks.tolist()]
        if lc_geom is not None:
            for j in np.flatnonzero(lc_geom[0] != 0).tolist():
                self.last_lane_changes[ids[j]] = {
                    "side": int(lc_geom[0][j]),
                    "probability": float(lc_geom[4][j]),
                    "rate": float(lc_geom[5][j]),
                    "offset": float(lc_geom[6][j]),
                }
        for j, aid in enumerate(ids):
            out[aid] = [self._still(vehicles[int(ks[j])], n, dt, 1.0 - self.start_probability)] if stopped[j] else []
        # The hypotheses' paths end to end, then padded to one (H, M) batch.
        plen = batch.count[path]
        ends = np.cumsum(plen)
        flat = batch.flat[np.repeat(batch.start[path] - (ends - plen), plen) + np.arange(int(ends[-1]))]
        hstart = ends - plen
        X, Y, plen = padded_flat(g.x[flat], g.y[flat], plen, g.step, extra=int(20 / g.step) + 12)
        is_lc = lc_path[path]
        if is_lc.any():
            r = np.flatnonzero(is_lc)
            side, width, f0, length = (col[owner[r]] for col in lc_geom[:4])
            cols = np.minimum(np.arange(X.shape[1])[None, :], plen[r][:, None] - 1)
            heading = g.heading[flat[hstart[r][:, None] + cols]]
            X[r], Y[r] = lc.shifted_path(X[r], Y[r], heading, side, width, f0, length)
            self.stats["lane_change"] += len(np.unique(owner[r]))
            for j, k in zip(owner[r].tolist(), (q[r] + stopped[owner[r]]).tolist(), strict=True):
                self.last_lane_changes[ids[j]].setdefault("hypotheses", []).append(k)
        me = ks[owner]
        v0a, a0a = v[owner], a[owner]
        x0, y0, yaw0 = state[me, 0], state[me, 1], state[me, 2]
        speeds = None
        if self.interaction:
            m = int(plen.max())
            N = np.zeros((len(owner), m), np.int64)
            valid = np.arange(m)[None, :] < plen[:, None]
            N[valid] = flat
            seg = np.hypot(np.diff(X[:, :m], axis=1), np.diff(Y[:, :m], axis=1))
            S = np.concatenate([np.zeros((len(owner), 1)), np.cumsum(seg, axis=1)], axis=1)
            self._n, self._dt = n, dt
            flags = self._stop_flags(gt) if gt is not None else np.zeros(g.n_nodes, np.int8)
            speeds = self._speeds(
                N, valid, S, me, occ, (u_v, u_len, u_a), v0a, a0a, u_len[me], flags, starting, holding, yielding
            )
        if speeds is not None and n % 2 == 0 and n >= 2:
            # Pure pursuit at twice the output step (half the per-step numpy calls), then linear
            # interpolation back to dt: the paths are smooth at 0.2 s (yaw interpolated unwrapped).
            xc, yc, yawc = pure_pursuit(
                X, Y, x0, y0, yaw0, v0a, a0a, n // 2, 2 * dt, spacing=g.step, speeds=speeds[:, ::2]
            )
            xs, ys, yaws = np.empty((len(owner), n + 1)), np.empty((len(owner), n + 1)), np.empty((len(owner), n + 1))
            uy = np.unwrap(yawc, axis=1)
            for fine, coarse in ((xs, xc), (ys, yc), (yaws, uy)):
                fine[:, ::2] = coarse
                fine[:, 1::2] = 0.5 * (coarse[:, :-1] + coarse[:, 1:])
            yaws = np.angle(np.exp(1j * yaws))
            yaws[:, 0] = yaw0
        else:
            xs, ys, yaws = pure_pursuit(X, Y, x0, y0, yaw0, v0a, a0a, n, dt, spacing=g.step, speeds=speeds)
        for aid, p, x, y, yaw in zip(
            [ids[j] for j in owner.tolist()], probs.tolist(), xs.tolist(), ys.tolist(), yaws.tolist(), strict=True
        ):
            out[aid].append(Prediction(probability=p, dt=dt, x=x, y=y, yaw=yaw))

    def _lane_changes(
        self, both: PathBatch, n_vehicles: int, cand: tuple[np.ndarray, ...], v: np.ndarray
    ) -> tuple[PathBatch, np.ndarray, tuple[np.ndarray, ...] | None]:
        """Merge the lane-change paths of the vehicles with lateral evidence (see :mod:`lane_change`).

        ``both`` holds the paths of the ``n_vehicles`` vehicles (owners ``0 .. n - 1``), then those from
        the target nodes of the candidates ``cand`` (owners ``n + c``).  Returns the merged batch (per
        vehicle: its keep-lane paths, probabilities times ``1 - p``, then up to ``max_paths``
        target-lane paths sharing ``p``), a per-path lane-change flag and, per vehicle, (side (0:
        none), W, f0, L, p, rate, offset) for the shifted geometry.
        """
        model = self.lane_change
        rows, side, _, p, width, offset, rate = cand
        mine = both.owner < n_vehicles
        batch, lb = _select(both, np.flatnonzero(mine)), _select(both, np.flatnonzero(~mine))
        lb.owner = lb.owner - n_vehicles
        flags = np.zeros(len(batch.owner), bool)
        n_keep = np.bincount(batch.owner, minlength=n_vehicles)
        first = np.r_[True, lb.owner[1:] != lb.owner[:-1]] if len(lb.owner) else np.zeros(0, bool)
        rank = np.arange(len(lb.owner)) - np.maximum.accumulate(np.where(first, np.arange(len(lb.owner)), 0))
        room = np.minimum(model.max_paths, self.max_hypotheses - n_keep[rows])
        take = np.flatnonzero((rank < room[lb.owner]) & (n_keep[rows][lb.owner] > 0))
        if not len(take):
            return batch, flags, None
        node_count = n_vehicles
        cand = lb.owner[take]  # candidate index per kept path
        share = np.bincount(cand, weights=lb.probability[take], minlength=len(rows))
        p_path = p[cand] * lb.probability[take] / np.where(share[cand] > 0, share[cand], 1.0)
        has = np.bincount(cand, minlength=len(rows)) > 0
        p_vehicle = np.zeros(node_count)
        p_vehicle[rows[has]] = p[has]
        keep_prob = batch.probability * (1.0 - p_vehicle[batch.owner])
        owner = np.concatenate([batch.owner, rows[cand]])
        order = np.argsort(owner, kind="stable")
        merged = PathBatch(
            owner=owner[order],
            probability=np.concatenate([keep_prob, p_path])[order],
            length=np.concatenate([batch.length, lb.length[take]])[order],
            start=np.concatenate([batch.start, lb.start[take]])[order],
            count=np.concatenate([batch.count, lb.count[take]])[order],
            flat=batch.flat,
            lane_sets=batch.lane_sets,
            lane_set=np.concatenate([batch.lane_set, lb.lane_set[take]])[order],
            lane_item=np.concatenate([batch.lane_item, lb.lane_item[take]])[order],
        )
        flags = np.concatenate([flags, np.ones(len(take), bool)])[order]
        f0, length = lc.remaining(model, width, offset, rate, v[rows])
        geom = [np.zeros(node_count) for _ in range(7)]
        for q, values in zip(geom, (side, width, f0, length, p, rate, offset), strict=True):
            q[rows[has]] = values[has]
        return merged, flags, tuple(geom)

    def _entry_ahead_many(self, batch: PathBatch, rows: np.ndarray, v: np.ndarray, length: np.ndarray) -> np.ndarray:
        """:meth:`_entry_ahead` of paths ``rows`` of ``batch`` (vehicles at speeds ``v``, of ``length``)."""
        cnt = batch.count[rows]
        cols = np.arange(int(cnt.max()))[None, :]
        inside = cols < cnt[:, None]
        nodes = batch.flat[np.where(inside, batch.start[rows][:, None] + cols, 0)]
        j = lon.first_hit(inside & self.junction_entry_nodes[nodes])
        gap = j * self.graph.step - 0.5 * length - self.idm.s0_stop
        ok = (j > 0) & (gap > 0.5)
        return ok & (v * v / (2.0 * np.where(ok, gap, 1.0)) <= self.idm.b)


def _select(batch: PathBatch, rows: np.ndarray) -> PathBatch:
    """The paths ``rows`` of ``batch`` (sharing its node and lane-set storage)."""
    return PathBatch(
        owner=batch.owner[rows],
        probability=batch.probability[rows],
        length=batch.length[rows],
        start=batch.start[rows],
        count=batch.count[rows],
        flat=batch.flat,
        lane_sets=batch.lane_sets,
        lane_set=batch.lane_set[rows],
        lane_item=batch.lane_item[rows],
    )


def _finite_state(actor: Actor) -> bool:
    """Whether x, y, yaw, v and a of ``actor`` are finite numbers."""
    try:
        state = (float(actor.x), float(actor.y), float(actor.yaw), float(actor.v), float(actor.a))
    except (TypeError, ValueError):
        return False
    return all(math.isfinite(q) for q in state)


class _LazyPaths(Mapping):
    """``Predictor.last_paths``: actor id -> its :class:`BranchPath` list, built on access."""

    def __init__(self, batch: PathBatch, ids: list[str]) -> None:
        self._batch = batch
        self._index = {aid: j for j, aid in enumerate(ids)}

    def __getitem__(self, aid: str) -> list[BranchPath]:
        return self._batch.paths_of(self._index[aid])

    def __iter__(self):
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)
