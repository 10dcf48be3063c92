"""The simulated world of one scenario run: ego, NPC vehicles, pedestrians and traffic lights.

:meth:`World.from_scenario` builds everything from a :class:`~services.simulator.world.scenario.Scenario`
and a seed; :meth:`World.step` advances one tick (0.05 s by default) following the agent's latest
:class:`~schemas.session.AgentCommand`; :meth:`World.ground_truth` is what the simulator publishes.
No middleware here: the service wraps it.

Determinism: one ``numpy.random.Generator`` seeded with the scenario seed, drawn in a fixed order
(light offsets, NPC spawns, NPC driver parameters and routes, pedestrian spawns; then during the run,
route choices in vehicle order and pedestrian choices in pedestrian order), and no wall-clock or
hash-order dependence, so the same scenario and seed give bit-identical ground truth.  Cyclists
(``traffic.cyclists`` random ones, ``type: cyclist`` actors) draw their spawns, parameters and routes
from child generators of the same seed (:func:`~services.simulator.world.traffic.cyclist_rng`), so
a scenario without cyclists runs exactly as it did before they existed.

Every tick, in order: the scripted triggers are checked against the ego at the tick's start; the
NPCs and pedestrians move (seeing the ego and the lights as they were at the tick's start); the ego's
controller and bicycle move it; time advances and the lights switch.
"""

from __future__ import annotations

import math

import numpy as np

from paas.maps import DRIVABLE_LANE_TYPES, RoadMap, RoutingError, plan_route
from paas.maps import Route as MapRoute
from paas.maps.towns import load_town
from schemas.session import Actor, AgentCommand, EgoTruth, GroundTruth, Route
from services.simulator.world.controller import ControllerParams, TrackingController
from services.simulator.world.lights import LightController
from services.simulator.world.network import LaneNetwork, network_for
from services.simulator.world.pedestrians import CROSS, WAIT, WALK, Pedestrians, PedestrianSpec
from services.simulator.world.scenario import PedestrianActor, Scenario, Trigger, VehicleActor
from services.simulator.world.traffic import (
    BEHAVIOURS,
    CUT_IN,
    CYCLIST_SIZE,
    EgoView,
    Traffic,
    VehicleSpec,
    cyclist_rng,
    pick_spawn,
    spawn_samples,
)
from services.simulator.world.vehicle import Bicycle, VehicleParams

DT = 0.05
CLEAR_AHEAD = 100.0  # m of the ego's route kept free of random traffic at the start


class World:
    """One scenario run (see module doc)."""

    def __init__(
        self,
        scenario: Scenario,
        *,
        seed: int | None = None,
        session: str = "local",
        roadmap: RoadMap | None = None,
        vehicle: VehicleParams | None = None,
        controller: ControllerParams | None = None,
    ) -> None:
        self.scenario = scenario
        self.seed = scenario.seed if seed is None else int(seed)
        self.session = session
        self.rng = np.random.default_rng(self.seed)
        if roadmap is None:
            try:
                roadmap = load_town(scenario.town)
            except FileNotFoundError as exc:
                raise scenario.error("town", str(exc)) from None
        self.roadmap = roadmap
        self.net: LaneNetwork = network_for(roadmap)
        st = scenario.start
        goal: tuple[float, ...] = (scenario.goal.x, scenario.goal.y)
        if scenario.goal_yaw is not None:
            goal = (*goal, scenario.goal_yaw)
        try:
            self.map_route: MapRoute = plan_route(roadmap, (st.x, st.y, st.yaw), goal)
        except RoutingError as exc:
            raise scenario.error("start", f"the route does not plan: {exc}") from None
        self._route_tables()
        try:
            self.lights = LightController(self.net, self.rng, overrides=scenario.lights)
        except (KeyError, ValueError) as exc:
            raise scenario.error("lights", str(exc)) from None
        self.vehicle_params = vehicle or VehicleParams()
        self.ego = Bicycle.from_centre(self.vehicle_params, st.x, st.y, st.yaw, scenario.start_speed)
        self.controller = TrackingController(self.vehicle_params, controller)
        self.command: AgentCommand | None = None
        self.tick = 0
        self._prestepped: float | None = None  # dt of a prestep() not yet followed by step()
        self.time = 0.0
        self._route_k = 0
        self._triggers: list[tuple[str, int, Trigger]] = []
        self._build_vehicles()
        self._build_pedestrians()

    @classmethod
    def from_scenario(cls, scenario: Scenario, seed: int | None = None, **kwargs) -> World:
        """A world for ``scenario`` with ``seed`` (default: the scenario's first seed)."""
        return cls(scenario, seed=seed, **kwargs)

    # --- construction -------------------------------------------------------------------------

    def _route_tables(self) -> None:
        """Per route point: its lane index and the next junction entry (connector lane, route s)."""
        mr, net = self.map_route, self.net
        self.route_x, self.route_y = mr.x, mr.y
        lane_idx = np.array([net.index.get(k, -1) for k in mr.lanes], dtype=np.int64)
        self.route_lanes = lane_idx
        pl = lane_idx[mr.lane_index]
        self.route_point_lane = pl
        inj = np.where(pl >= 0, net.in_junction[np.maximum(pl, 0)], False)
        n = len(pl)
        entry_lane = np.full(n, -1, dtype=np.int64)
        entry_s = np.full(n, math.inf)
        # Backwards: a point sees the nearest junction start after it; inside a junction, the next one.
        nxt_lane, nxt_s = -1, math.inf
        for i in range(n - 1, -1, -1):
            entry_lane[i], entry_s[i] = nxt_lane, nxt_s
            if inj[i] and (i == 0 or not inj[i - 1]):
                nxt_lane, nxt_s = int(pl[i]), float(mr.s[i])
        self.route_entry_lane = entry_lane
        self.route_entry_s = entry_s

    def _route_chain(self, lane: int) -> list[int]:
        """Lanes of the ego's route after ``lane``, up to its first lane change."""
        seq = [int(x) for x in self.route_lanes]
        if lane not in seq:
            return []
        out = []
        prev = lane
        for nxt in seq[seq.index(lane) + 1 :]:
            if nxt < 0 or nxt not in self.net.successors[prev]:
                break
            out.append(nxt)
            prev = nxt
        return out

    def _place_vehicle(self, actor: VehicleActor) -> tuple[int, float, float, float]:
        """(lane, s, lateral offset, yaw) of a scripted vehicle."""
        sc, net = self.scenario, self.net
        if actor.route_s is not None:
            mr = self.map_route
            if actor.route_s > mr.length:
                raise sc.error(actor.key + ".route_s", f"beyond the route's end ({mr.length:.0f} m)")
            k = int(np.searchsorted(mr.s, actor.route_s))
            k = min(k, len(mr.s) - 1)
            lane = int(self.route_point_lane[k])
            s, _ = net.project(lane, float(mr.x[k]), float(mr.y[k]))
            return lane, s, actor.offset, float(mr.heading[k])
        at = actor.at
        assert at is not None
        m = self.roadmap.nearest_lane(at.x, at.y, at.yaw, types=DRIVABLE_LANE_TYPES, max_heading_error=math.pi / 3)
        if m is None or m.key not in net.index:
            raise sc.error(actor.key + ".at", "no drivable lane with that heading near the point")
        half = 0.5 * float(self.roadmap.lanes[m.key].width[m.index])
        if abs(m.lateral) > half + 0.5:
            raise sc.error(actor.key + ".at", f"{abs(m.lateral):.1f} m off the nearest lane centre ({m.key})")
        return net.index[m.key], m.distance, actor.offset, m.heading

    def _build_vehicles(self) -> None:
        sc, net, rng = self.scenario, self.net, self.rng
        specs: list[VehicleSpec] = []
        for actor in sc.vehicles:
            lane, s, d, _ = self._place_vehicle(actor)
            if actor.route == "ego":
                route = self._route_chain(lane)
                if lane not in [int(x) for x in self.route_lanes]:
                    raise sc.error(actor.key + ".route", "route: ego, but the vehicle is not on the ego's route")
            elif actor.route == "random":
                route = []
            else:
                x, y, h, _ = net.pose(lane, s)
                try:
                    r = plan_route(self.roadmap, (x, y, h), (actor.route.x, actor.route.y))  # type: ignore[union-attr]
                except RoutingError as exc:
                    raise sc.error(actor.key + ".route", f"does not plan: {exc}") from None
                seq = [net.index[k] for k in r.lanes if k in net.index]
                route, prev = [], lane
                for nxt in seq[1:]:
                    if nxt not in net.successors[prev]:
                        break
                    route.append(nxt)
                    prev = nxt
            behaviour = BEHAVIOURS[actor.behaviour]
            parked = actor.behaviour == "parked"
            launch = actor.initial_speed if actor.initial_speed is not None else (actor.speed or 0.0)
            v = 0.0 if parked or actor.wait else launch
            specs.append(
                VehicleSpec(
                    id=actor.id,
                    lane=lane,
                    s=s,
                    v=v,
                    d=d,
                    length=actor.length,
                    width=actor.width,
                    height=actor.height,
                    behaviour=behaviour,
                    speed=actor.speed,
                    waiting=actor.wait,
                    launch_speed=0.0 if parked else launch,
                    decel=actor.decel,
                    hold=actor.hold,
                    side=1 if actor.side == "left" else -1,
                    duration=actor.duration,
                    door=actor.door,
                    route=route,
                    random_driver=False,
                    cyclist=actor.kind == "cyclist",
                    keep_right=actor.keep_right,
                )
            )
        traffic = sc.traffic
        cx, cy = self._spawn_centres()
        pool = spawn_samples(net, cx, cy, traffic.radius, "vehicle")
        pool = self._keep_clear(pool, specs)
        xs = [net.pose(sp.lane, sp.s)[0] for sp in specs]
        ys = [net.pose(sp.lane, sp.s)[1] for sp in specs]
        lanes = [sp.lane for sp in specs]
        ss = [sp.s for sp in specs]
        for k in range(traffic.vehicles):
            spot = self._take_spawn(rng, pool, xs, ys, lanes, ss, spacing=14.0)
            if spot is None:
                continue
            lane, s = spot
            limit = float(net.speed_limit[lane])
            if traffic.speed_cap is not None:
                limit = min(limit, traffic.speed_cap)
            # Slow enough to stop comfortably before the lane's end (a junction may follow).
            room = max(float(net.length[lane]) - s - 5.0, 0.0)
            v = min(float(rng.uniform(0.3, 0.7)) * limit, math.sqrt(2.0 * 2.0 * room))
            specs.append(VehicleSpec(id=f"npc-{k}", lane=lane, s=s, v=v))
        if traffic.cyclists:
            self._spawn_cyclists(specs, pool, xs, ys, lanes, ss)
        self.traffic = Traffic(
            net, rng, specs, speed_cap=traffic.speed_cap, spawn_pool=pool, lane_changes=traffic.lane_changes
        )
        for i, actor in enumerate(sc.vehicles):
            if actor.trigger is not None:
                self._triggers.append(("vehicle", i, actor.trigger))

    def _spawn_cyclists(self, specs: list[VehicleSpec], pool, xs: list, ys: list, lanes: list, ss: list) -> None:
        """Append ``traffic.cyclists`` random cyclists to ``specs`` (spawns from the cyclists' own generator)."""
        net, traffic = self.net, self.scenario.traffic
        rng = cyclist_rng(self.rng, 0)
        length, width, height = CYCLIST_SIZE
        for k in range(traffic.cyclists):
            spot = self._take_spawn(rng, pool, xs, ys, lanes, ss, spacing=10.0, clearance=4.0)
            if spot is None:
                continue
            lane, s = spot
            room = max(float(net.length[lane]) - s - 5.0, 0.0)
            v = min(float(rng.uniform(2.0, 4.0)), math.sqrt(2.0 * 1.5 * room))
            specs.append(
                VehicleSpec(
                    id=f"bike-{k}", lane=lane, s=s, v=v, length=length, width=width, height=height, cyclist=True
                )
            )

    def _take_spawn(
        self, rng, pool, xs: list, ys: list, lanes: list, ss: list, *, spacing: float, **extra
    ) -> tuple[int, float] | None:
        """Draw one random spawn ``(lane, s)`` clear of the ego and of every spawn taken so far, and record it as taken."""
        net = self.net
        ex, ey = self.ego.centre
        spot = pick_spawn(
            net,
            rng,
            pool,
            np.array(xs),
            np.array(ys),
            ex,
            ey,
            other_lane=np.array(lanes, dtype=np.int64),
            other_s=np.array(ss),
            min_ego=20.0,
            spacing=spacing,
            **extra,
        )
        if spot is not None:
            lane, s = spot
            x, y, _, _ = net.pose(lane, s)
            xs.append(x)
            ys.append(y)
            lanes.append(lane)
            ss.append(s)
        return spot

    def _keep_clear(self, pool: np.ndarray, specs: list[VehicleSpec]) -> np.ndarray:
        """Drop spawn samples on the first ``CLEAR_AHEAD`` m of the ego's route and near scripted vehicles.

        Random traffic must not change the scripted set-up (a random car between the ego and its lead).
        """
        mr, net = self.map_route, self.net
        near = mr.s <= CLEAR_AHEAD
        px = np.concatenate((mr.x[near], [net.pose(sp.lane, sp.s)[0] for sp in specs]))
        py = np.concatenate((mr.y[near], [net.pose(sp.lane, sp.s)[1] for sp in specs]))
        radius = np.concatenate((np.full(int(near.sum()), 3.0), np.full(len(specs), 15.0)))
        if len(pool) == 0 or len(px) == 0:
            return pool
        keep = np.ones(len(pool), dtype=bool)
        sx, sy = net.X[pool], net.Y[pool]
        for k in range(0, len(px), 256):
            dx = sx[:, None] - px[None, k : k + 256]
            dy = sy[:, None] - py[None, k : k + 256]
            keep &= ~np.any(dx * dx + dy * dy < radius[None, k : k + 256] ** 2, axis=1)
        return pool[keep]

    def _spawn_centres(self) -> tuple[np.ndarray, np.ndarray]:
        around = self.scenario.traffic.around
        if around is not None:
            return np.array([around.x]), np.array([around.y])
        return self.route_x[::4], self.route_y[::4]

    def _across(self, x: float, y: float, heading: float, max_distance: float = 40.0) -> tuple[float, float]:
        """Where a walk from (x, y) along ``heading`` straight across the road reaches the far side."""
        rm = self.roadmap
        c, s = math.cos(heading), math.sin(heading)
        seen_road = False
        last_road = (x, y)
        for k in range(1, int(max_distance / 0.5) + 1):
            px, py = x + c * 0.5 * k, y + s * 0.5 * k
            m = rm.nearest_lane(px, py, types=DRIVABLE_LANE_TYPES)
            on_road = m is not None and abs(m.lateral) <= 0.5 * float(rm.lanes[m.key].width[m.index]) + 0.05
            if on_road:
                seen_road = True
                last_road = (px, py)
            elif seen_road:
                hit = self.net.nearest_sidewalk(px, py, max_distance=1.0)
                if hit is not None or math.hypot(px - last_road[0], py - last_road[1]) >= 2.0:
                    return px + c * 1.0, py + s * 1.0
        return last_road[0] + c * 2.0, last_road[1] + s * 2.0

    def _pedestrian_spec(self, actor: PedestrianActor) -> PedestrianSpec:
        sc, net = self.scenario, self.net
        if actor.behaviour == "walk":
            at = actor.at
            assert at is not None
            hit = net.nearest_sidewalk(at.x, at.y, max_distance=3.0)
            if hit is None:
                raise sc.error(actor.key + ".at", "no sidewalk within 3 m")
            lane, s, _ = hit
            _, lat = net.project(lane, at.x, at.y)
            h = net.pose(lane, s)[2]
            d = 1 if actor.yaw is None or math.cos(actor.yaw - h) >= 0 else -1
            return PedestrianSpec(actor.id, at.x, at.y, speed=actor.speed, mode=WALK, lane=lane, s=s, dir=d, offset=lat)
        if actor.hidden_behind is not None:
            ti = self.traffic.index_of(actor.hidden_behind)
            tr = self.traffic
            vx, vy, vyaw = float(tr.x[ti]), float(tr.y[ti]), float(tr.yaw[ti])
            side = 1.0 if tr.d_static[ti] <= 0 else -1.0
            fx, fy = math.cos(vyaw), math.sin(vyaw)
            nx, ny = -fy * side, fx * side
            ahead = 0.5 * tr.length[ti] + 0.6
            inward = 0.5 * tr.base_width[ti] - 0.6
            x0, y0 = vx + fx * ahead + nx * inward, vy + fy * ahead + ny * inward
            cross_heading = math.atan2(ny, nx)
        else:
            assert actor.at is not None
            x0, y0 = actor.at.x, actor.at.y
            m = self.roadmap.nearest_lane(x0, y0, types=DRIVABLE_LANE_TYPES)
            cross_heading = 0.0 if m is None else m.heading + (math.pi / 2 if m.lateral < 0 else -math.pi / 2)
        end = (actor.to.x, actor.to.y) if actor.to is not None else self._across(x0, y0, cross_heading)
        mode = WAIT if actor.trigger is not None else CROSS
        return PedestrianSpec(
            actor.id, x0, y0, speed=actor.speed, mode=mode, path=[end], then_walk=actor.then == "walk"
        )

    def _build_pedestrians(self) -> None:
        sc, net, rng = self.scenario, self.net, self.rng
        specs = [self._pedestrian_spec(p) for p in sc.pedestrians]
        traffic = sc.traffic
        if traffic.pedestrians and len(net.sidewalks):
            cx, cy = self._spawn_centres()
            pool = spawn_samples(net, cx, cy, traffic.radius, "pedestrian")
            xs = [sp.x for sp in specs]
            ys = [sp.y for sp in specs]
            for k in range(traffic.pedestrians):
                spot = pick_spawn(net, rng, pool, np.array(xs), np.array(ys), math.inf, math.inf, clearance=1.0)
                if spot is None:
                    continue
                lane, s = spot
                w = float(net.pose(lane, s)[3])
                off = float(rng.uniform(-1.0, 1.0)) * max(0.5 * w - 0.4, 0.0)
                d = 1 if rng.random() < 0.5 else -1
                speed = float(rng.uniform(1.0, 1.6))
                x, y, h, _ = net.pose(lane, s)
                px, py = x - math.sin(h) * off, y + math.cos(h) * off
                xs.append(px)
                ys.append(py)
                specs.append(
                    PedestrianSpec(
                        f"ped-{k}",
                        px,
                        py,
                        speed=speed,
                        mode=WALK,
                        lane=lane,
                        s=s,
                        dir=d,
                        offset=off,
                        cross_prob=traffic.crossing_probability,
                    )
                )
        self.peds = Pedestrians(net, rng, specs)
        for i, actor in enumerate(sc.pedestrians):
            if actor.trigger is not None:
                self._triggers.append(("pedestrian", i, actor.trigger))

    # --- the ego on the lane network -----------------------------------------------------------

    def _ego_view(self) -> EgoView:
        net, p = self.net, self.vehicle_params
        x, y = self.ego.centre
        st = self.ego.state
        view = EgoView(x=x, y=y, yaw=st.yaw, v=st.v, length=p.length, width=p.width)
        rx, ry = self.route_x, self.route_y
        k0 = max(0, self._route_k - 20)
        k1 = min(len(rx), self._route_k + 120)
        d2 = (rx[k0:k1] - x) ** 2 + (ry[k0:k1] - y) ** 2
        k = k0 + int(np.argmin(d2))
        best = float(d2[k - k0])
        if best > 25.0:
            d2 = (rx - x) ** 2 + (ry - y) ** 2
            k = int(np.argmin(d2))
            best = float(d2[k])
        if best <= 25.0 and self.route_point_lane[k] >= 0:
            self._route_k = k
            lane = int(self.route_point_lane[k])
            s, lat = net.project(lane, x, y)
            view.lane, view.s, view.d = lane, s, lat
            if self.route_entry_lane[k] >= 0:
                view.entry_lane = int(self.route_entry_lane[k])
                view.entry_dist = float(self.route_entry_s[k] - self.map_route.s[k])
            return view
        m = self.roadmap.nearest_lane(x, y, st.yaw, types=DRIVABLE_LANE_TYPES)
        if m is not None and m.key in net.index and m.offset < 3.0:
            view.lane, view.s, view.d = net.index[m.key], m.distance, m.lateral
        return view

    # --- running ------------------------------------------------------------------------------

    def apply(self, command: AgentCommand | None) -> None:
        """Follow ``command``'s trajectory from now on (None or an error answer: brake to a stop)."""
        self.command = command
        if command is None or command.status == "error":
            self.controller.set_trajectory(None, self.time)
        else:
            self.controller.set_trajectory(command.trajectory, command.stamp)

    def _fire_triggers(self, view: EgoView) -> None:
        """Fire the scripted triggers due at this tick (distance triggers: to their point, else to the actor)."""
        keep = []
        for kind, i, trig in self._triggers:
            fired = trig.time is not None and self.time >= trig.time - 1e-9
            if trig.ego_within is not None:
                if trig.point is not None:
                    px, py = trig.point.x, trig.point.y
                elif kind == "pedestrian":
                    px, py = float(self.peds.x[i]), float(self.peds.y[i])
                else:
                    px, py = float(self.traffic.x[i]), float(self.traffic.y[i])
                fired = math.hypot(view.x - px, view.y - py) <= trig.ego_within
            if not fired:
                keep.append((kind, i, trig))
                continue
            if kind == "pedestrian":
                self.peds.trigger(i)
                continue
            route_after = None
            if self.traffic.behaviour[i] == CUT_IN:
                target = self.net.adjacent(int(self.traffic.lane[i]), int(self.traffic.side[i]))
                if target is not None:
                    route_after = self._route_chain(target)
            self.traffic.trigger(i, self.time, route_after=route_after)
        self._triggers = keep

    def step(self, dt: float = DT, command: AgentCommand | None = None) -> None:
        """Advance the world by ``dt`` seconds; a given ``command`` replaces the trajectory followed."""
        if command is not None:
            self.apply(command)
        if self._prestepped is None:
            self.prestep(dt)
        elif self._prestepped != dt:
            raise ValueError(f"prestep({self._prestepped}) then step({dt}): the time steps differ")
        self._prestepped = None
        steer, accel = self.controller.command(self.ego.state, self.time, dt)
        self.ego.step(steer, accel, dt)
        self.tick += 1
        self.time = round(self.time + dt, 9)
        self.lights.update(self.time)

    def prestep(self, dt: float = DT) -> None:
        """The part of the next ``step(dt)`` the agent's command cannot change: triggers, NPCs, pedestrians.

        They react to the ego's current state (not to its next command), so a lockstep loop runs this while
        it waits for the agent and `step` then moves only the ego: the same states, bit for bit, as one
        `step`. Idempotent until that `step`."""
        if self._prestepped is not None:
            if self._prestepped != dt:
                raise ValueError(f"prestep({self._prestepped}) and prestep({dt}) before one step")
            return
        view = self._ego_view()
        self._fire_triggers(view)
        peds = self.peds
        self.traffic.step(self.time, dt, view, self.lights, peds.x, peds.y)
        peds.step(dt)
        self._prestepped = dt

    # --- outputs ------------------------------------------------------------------------------

    @property
    def route(self) -> Route:
        """The global plan as the wire's Route (for this world's session id)."""
        return self.route_message(self.session)

    def route_message(self, session: str) -> Route:
        """The global plan as a schemas.session.Route."""
        mr, net = self.map_route, self.net
        speed = np.where(np.isnan(mr.speed_limit), self.scenario.speed_cap, mr.speed_limit)
        names = [net.lane_key(int(li)) if li >= 0 else "" for li in self.route_point_lane]
        return Route(
            session=session,
            town=self.scenario.town,
            x=mr.x.tolist(),
            y=mr.y.tolist(),
            lanes=names,
            width=mr.width.tolist(),
            speed_limit=speed.tolist(),
            lane_change=[bool(b) for b in mr.lane_change],
            length=float(mr.length),
        )

    def ego_truth(self) -> EgoTruth:
        """The ego's true state (box centre)."""
        st, p = self.ego.state, self.vehicle_params
        x, y = self.ego.centre
        return EgoTruth(
            x=x, y=y, yaw=st.yaw, v=st.v, a=st.a, kappa=self.ego.kappa, steer=st.steer, length=p.length, width=p.width
        )

    def actors(self) -> list[Actor]:
        """Every NPC vehicle and pedestrian as the wire's Actor."""
        tr, pd = self.traffic, self.peds
        out = [
            Actor(
                id=tr.ids[i],
                kind="cyclist" if tr.cyclist[i] else "vehicle",
                x=float(tr.x[i]),
                y=float(tr.y[i]),
                yaw=float(tr.yaw[i]),
                v=float(tr.v[i]),
                a=float(tr.a[i]),
                length=float(tr.length[i]),
                width=float(tr.width[i]),
                height=float(tr.height[i]),
            )
            for i in range(tr.n)
        ]
        out.extend(
            Actor(
                id=pd.ids[i],
                kind="pedestrian",
                x=float(pd.x[i]),
                y=float(pd.y[i]),
                yaw=float(pd.yaw[i]),
                v=float(pd.v[i]),
                length=float(pd.length[i]),
                width=float(pd.width[i]),
                height=float(pd.height[i]),
            )
            for i in range(pd.n)
        )
        return out

    def ground_truth(self, session_id: str | None = None) -> GroundTruth:
        """The world at the current tick, as published on ``.../ground_truth``."""
        return GroundTruth(
            session=self.session if session_id is None else session_id,
            tick=self.tick,
            stamp=self.time,
            ego=self.ego_truth(),
            actors=self.actors(),
            traffic_lights=self.lights.messages(),
        )

    @property
    def speed_cap(self) -> float:
        """The scenario's cap on the ego's desired speed, m/s."""
        return self.scenario.speed_cap

    @property
    def timed_out(self) -> bool:
        """True once sim time reached the scenario's timeout."""
        return self.time >= self.scenario.timeout - 1e-9
