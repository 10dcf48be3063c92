"""Per-actor trajectory hypotheses from ground truth (paper Section III-D, "Trajectory Prediction").

:class:`Predictor` turns a :class:`schemas.session.GroundTruth` into
``{actor_id: [schemas.planner.Prediction, ...]}`` (sample 0 = the actor's pose at the frame's
stamp, one sample every ``dt`` up to ``horizon``):

* **vehicles** on the map: heading-aware node match (:mod:`~services.prediction.matching`), BFS
  branch paths of the distance travelled at constant clipped acceleration plus ``margin``
  (:mod:`~services.prediction.paths`), one pure-pursuit rollout per path
  (:mod:`~services.prediction.rollout`), probabilities as documented in ``paths``;
* **stopped vehicles** (v < ``stop_speed``): a stationary hypothesis (1 - ``start_probability``)
  and a "may start" one (``start_probability``, accelerating at ``start_accel``) along the most
  probable path;
* **off-map vehicles** (no node match), **pedestrians** and **cyclists**: constant velocity;
  ``static`` actors: stationary;
* unknown kinds and non-finite states are skipped with a logged warning.

Nothing raises on bad input; ``stats`` counts what happened in the last call (``totals``: all calls).
"""

from __future__ import annotations

import logging
import math
from collections import Counter

import numpy as np

from paas.maps import RoadMap
from schemas.planner import MAX_HYPOTHESES, Prediction
from schemas.session import Actor, GroundTruth
from services.prediction.graph import DenseLaneGraph, build_dense_graph
from services.prediction.matching import NodeMatcher
from services.prediction.paths import BranchPath, branch_paths
from services.prediction.rollout import constant_velocity, padded_paths, pure_pursuit, travelled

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
        start_probability: float = 0.1,
        start_accel: float = 1.0,
        max_hypotheses: int = MAX_HYPOTHESES,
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
        self.start_accel = start_accel
        self.max_hypotheses = max_hypotheses
        self.stats: Counter[str] = Counter()
        self.totals: Counter[str] = Counter()
        self.last_paths: dict[str, list[BranchPath]] = {}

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
        out: dict[str, list[Prediction]] = {}
        if not (math.isfinite(horizon) and math.isfinite(dt) and dt > 0 and horizon >= 0):
            self.stats["bad_request"] += 1
            log.warning("prediction skipped: bad horizon %r or dt %r", horizon, dt)
            self.totals.update(self.stats)
            return out
        n = round(horizon / dt)
        vehicles: list[Actor] = []
        cv: list[Actor] = []
        for actor in gt.actors:
            try:
                state = (float(actor.x), float(actor.y), float(actor.yaw), float(actor.v), float(actor.a))
            except (TypeError, ValueError):
                state = (math.nan,)
            if not all(math.isfinite(q) for q in state):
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
        self._vehicles(vehicles, cv, out, horizon, n, dt)
        if cv:
            xs, ys, yaws = constant_velocity(
                np.array([q.x for q in cv]),
                np.array([q.y for q in cv]),
                np.array([q.yaw for q in cv]),
                np.array([max(q.v, 0.0) for q in cv]),
                n,
                dt,
            )
            for i, actor in enumerate(cv):
                out[actor.id] = [
                    Prediction(probability=1.0, dt=dt, x=xs[i].tolist(), y=ys[i].tolist(), yaw=yaws[i].tolist())
                ]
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

    def _vehicles(
        self,
        vehicles: list[Actor],
        cv: list[Actor],
        out: dict[str, list[Prediction]],
        horizon: float,
        n: int,
        dt: float,
    ) -> None:
        if not vehicles:
            return
        self.stats["vehicle"] += len(vehicles)
        nodes = self.matcher.match_many(
            np.array([q.x for q in vehicles]), np.array([q.y for q in vehicles]), np.array([q.yaw for q in vehicles])
        )
        g = self.graph
        # One batch of rollouts for every path hypothesis of every vehicle.
        px: list[np.ndarray] = []
        py: list[np.ndarray] = []
        rows: list[tuple[str, float]] = []
        x0, y0, yaw0, v0, a0 = [], [], [], [], []
        for actor, node in zip(vehicles, nodes, strict=True):
            if node is None:
                self.stats["off_map"] += 1
                cv.append(actor)
                continue
            v = max(actor.v, 0.0)
            stopped = v < self.stop_speed
            a = max(actor.a, self.start_accel) if stopped else actor.a
            paths = self.paths_for(node, v, a, horizon)
            self.last_paths[actor.id] = paths
            if stopped:
                self.stats["stopped"] += 1
                out[actor.id] = [self._still(actor, n, dt, 1.0 - self.start_probability)]
                paths = paths[:1]
                probs = [self.start_probability]
            else:
                out[actor.id] = []
                probs = [p.probability for p in paths]
            for path, p in zip(paths, probs, strict=True):
                px.append(g.x[path.nodes])
                py.append(g.y[path.nodes])
                rows.append((actor.id, p))
                x0.append(actor.x)
                y0.append(actor.y)
                yaw0.append(actor.yaw)
                v0.append(v)
                a0.append(a)
        if not rows:
            return
        X, Y, _ = padded_paths(px, py, g.step, extra=int(20 / g.step) + 12)
        xs, ys, yaws = pure_pursuit(
            X, Y, np.array(x0), np.array(y0), np.array(yaw0), np.array(v0), np.array(a0), n, dt, spacing=g.step
        )
        for i, (aid, p) in enumerate(rows):
            out[aid].append(Prediction(probability=p, dt=dt, x=xs[i].tolist(), y=ys[i].tolist(), yaw=yaws[i].tolist()))
