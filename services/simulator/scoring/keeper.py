"""ScoreKeeper: scores one route tick by tick as the CARLA Leaderboard 1.0 does.

Feed it every ``GroundTruth`` (one per 0.05 s tick); read :meth:`ScoreKeeper.metrics`
at any time.  Per tick, in route_scenario's criteria order: route progress and
completion, outside-route-lanes bookkeeping, collisions, red lights, stop signs, route
deviation, agent blocked, then the route timeout.  The route ends on completion (RC 100 %),
deviation, blocked or timeout; route completion stays frozen from then on and further
frames are ignored.

Scores (statistics_manager.compute_route_statistics):

* RC (``score_route``) - percent of the route passed, 100 on completion;
* IP (``score_penalty``) - product of the infraction factors, including
  ``1 - pct / 100`` for the share of the route driven outside route lanes (Leaderboard 1.0
  puts that in the penalty, not in the completion);
* DS (``score_composed``) = max(RC x IP, 0).
"""

from __future__ import annotations

import math
import time

from paas.maps import RoadMap
from schemas.session import GroundTruth, Infraction, Metrics, Route, RouteEnd
from services.simulator.world.buildings import StaticBoxes, statics_for

from .geometry import RoutePath
from .mapview import MapView
from .rules import (
    OFFROAD_MAX,
    BlockedRule,
    CollisionRule,
    Frame,
    InRouteRule,
    OutsideRouteLanesRule,
    RedLightRule,
    RouteCompletionRule,
    StopSignRule,
    route_timeout,
)

# The progress window: the Leaderboard's criteria look 2-5 waypoints (1 m apart) ahead per tick.
MIN_WINDOW = 5.0  # m


class ScoreKeeper:
    """Leaderboard 1.0 scorer of one route (pure: no middleware).

    ``timeout_s`` overrides the Leaderboard timeout ``int(0.8 s/m x route length + 5 s)``.
    ``statics`` are the roadside buildings and poles the ego may hit (layout collisions); by default
    the map's own (:func:`~services.simulator.world.buildings.statics_for`), ``False`` for none.
    ``end`` is "running" until the route ends, then "completed", "deviated", "blocked",
    "timeout" or, after :meth:`close`, the reason given there.
    """

    def __init__(
        self,
        route: Route,
        road_map: RoadMap,
        *,
        scenario: str,
        seed: int,
        session: str,
        timeout_s: float | None = None,
        statics: StaticBoxes | bool | None = None,
    ) -> None:
        self.route = route
        self.path = RoutePath(route.x, route.y)
        self.view = MapView(road_map, route.lanes)
        self.scenario, self.seed, self.session = scenario, seed, session
        self.timeout_s = route_timeout(self.path.length) if timeout_s is None else float(timeout_s)
        self.end: RouteEnd = "running"
        self.late_ticks = 0
        self._completion = RouteCompletionRule(self.path)
        self._outside = OutsideRouteLanesRule(self.view)
        if statics is None or statics is True:
            statics = statics_for(road_map)
        self._collisions = CollisionRule(statics=statics or None)
        self._red_lights = RedLightRule(self.view)
        self._stops = StopSignRule(self.view)
        self._in_route = InRouteRule(self.path)
        self._blocked = BlockedRule()
        self._events: list[Infraction] = []
        self._s = 0.0
        self._t0: float | None = None
        self._t = 0.0
        self._stamp = 0.0
        self._wall0: float | None = None
        self._wall = 0.0

    @property
    def finished(self) -> bool:
        """True once the route has ended (further frames are ignored)."""
        return self.end != "running"

    @property
    def route_completion(self) -> float:
        """RC in percent (frozen once the route ends)."""
        return self._completion.percent

    def record_late_tick(self, count: int = 1) -> None:
        """Count ticks whose agent answer missed the deadline (reported in Metrics.late_ticks)."""
        self.late_ticks += count

    def update(self, gt: GroundTruth) -> None:
        """Advance every criterion by one tick."""
        if self.finished:
            return
        now = time.perf_counter()
        if self._t0 is None:
            self._t0, self._wall0 = gt.stamp, now
        dt = max(0.0, gt.stamp - self._t0 - self._t)
        self._t, self._stamp = gt.stamp - self._t0, gt.stamp
        self._wall = now - (self._wall0 or now)
        ego = gt.ego

        window = max(MIN_WINDOW, 2.0 * abs(ego.v) * dt + 1.0)
        s, dist = self.path.project(ego.x, ego.y, self._s, self._s + window)
        ds = 0.0
        if dist < OFFROAD_MAX and s > self._s:  # progress counts only while the ego is in route
            ds, self._s = s - self._s, s
        f = Frame(
            stamp=gt.stamp,
            t=self._t,
            ego=ego,
            actors=gt.actors,
            lights=gt.traffic_lights,
            wp=self.view.waypoint(ego.x, ego.y),
            route_s=self._s,
            route_ds=ds,
            route_dist=dist,
        )

        completed = self._completion.update(f)
        self._outside.update(f)
        self._events += self._collisions.update(f)
        self._events += self._red_lights.update(f)
        stop = self._stops.update(f)
        if stop is not None:
            self._events.append(stop)
        if completed:
            self.end = "completed"
            return
        deviation = self._in_route.update(f)
        if deviation is not None:
            self._events.append(deviation)
            self.end = "deviated"
            return
        blocked = self._blocked.update(f)
        if blocked is not None:
            self._events.append(blocked)
            self.end = "blocked"
            return
        if self._t >= self.timeout_s:
            detail = f"Route timeout after {self._t:.2f} s (limit {self.timeout_s:.0f} s)"
            self._events.append(Infraction(kind="route_timeout", stamp=gt.stamp, x=ego.x, y=ego.y, detail=detail))
            self.end = "timeout"

    def close(self, end: RouteEnd = "aborted") -> Metrics:
        """End a route that is still running (e.g. the session stopped) and return the final metrics."""
        if not self.finished:
            self.end = end
        return self.metrics()

    def infractions(self) -> list[Infraction]:
        """Infractions so far, plus the outside-route-lanes event as it would be registered now."""
        events = list(self._events)
        outside = self._outside.infraction(self._stamp)
        if outside is not None:
            events.append(outside)
        return events

    def metrics(self) -> Metrics:
        """Running or final scores of the route."""
        events = self.infractions()
        penalty = math.prod(e.penalty for e in events)
        rc = self._completion.percent
        return Metrics(
            session=self.session,
            scenario=self.scenario,
            seed=self.seed,
            stamp=self._stamp,
            route_completion=rc,
            infraction_penalty=penalty,
            driving_score=max(rc * penalty, 0.0),
            route_length=self.path.length,
            distance_driven=rc / 100.0 * self.path.length,
            end=self.end,
            infractions=events,
            late_ticks=self.late_ticks,
            sim_time=self._t,
            wall_time=self._wall,
        )
