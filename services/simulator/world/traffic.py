"""NPC vehicles: IDM car following along lane-graph routes, with junction rules, lights, signs and scripts.

Every vehicle is a row of state arrays: lane index and distance ``s`` of its box centre along the lane
(:class:`~services.simulator.world.network.LaneNetwork`), speed, acceleration and a lateral offset
``d`` from the centreline (driver wander, lane changes, parked offsets).  Its route is a table of the
next ``K`` lanes with their start distances (``R``, ``RO``); random routes pick a successor at each
junction (preferring lanes that never dead-end) and are hidden from the agent; a vehicle that still
reaches a dead end reappears, under a new id, at a free spot away from the ego.  One step is a few
dozen numpy operations over the whole population (``step``); only lane transitions, respawns and
scripted events run per vehicle.  ``diag`` keeps the last step's per-vehicle decisions for tools.

Longitudinal model, IDM: ``a = a_max [1 - (v/v0)^4 - (s*/s)^2]`` with ``s* = s0 + v T + v dv /
(2 sqrt(a_max b))``, taking the most restrictive of three leaders: the nearest vehicle ahead on the
route's lanes (NPCs and the ego, where their lateral offsets overlap), a standing virtual leader at a
stop line (red or yellow light, stop sign, junction yield), and the nearest obstacle inside the
corridor swept by the route ahead (the ego's body as three circles, other NPCs' as two, pedestrians
as one).  Within 1 m of its minimum gap behind a standing leader a slow vehicle stops instead of
creeping on.  The desired speed ``v0`` is the lane limit times the driver's factor (or a scripted
speed), lowered ahead of curves so that lateral acceleration stays near 3 m/s^2.

Lights: a vehicle stops at the stop line on red if it still can (braking <= 6 m/s^2; a vehicle that
had committed on green then gives its commitment up) and on yellow if it can do so comfortably;
otherwise it goes.  A vehicle that waited at the line through green (a left turner held by oncoming
traffic) may still go on yellow when permitted, and on red it *clears* the junction: it then waits
only for occupants, and occupies the junction itself, so the next phase's traffic yields to it.
Stop signs: stop (below 0.3 m/s within 4 m of the line for 1 s), then proceed as a yielding approach.

Junction rule (the documented contract, kept simple so that it is robust):

1. A vehicle about to enter a junction connector needs *permission*, re-checked every step until it
   *commits* (its front within its comfortable stopping distance of the entry, or it can no longer
   stop).  Committed vehicles and vehicles on a connector *occupy* the junction.
2. Permission needs (a) room for the whole vehicle behind its leader beyond the connector, or a
   leader moving off (nobody blocks the box); (b) no occupant on a conflicting connector that has
   not yet cleared the conflict zone (connectors conflict when their centrelines come within 2.4 m:
   crossing, merging and diverging paths); (c) no *approacher* with priority on a conflicting
   connector.  Approachers are the first vehicles of their queues within max(30 m, 4 s) of an
   entry, not held by a red light or a pending stop; the ego is one while it moves (> 1 m/s), and
   an occupant once on a connector or within its stopping distance of the entry.
3. Priority among approachers is a strict total order: the manoeuvre rank (straight 3, right turn 2,
   left turn 1, minus 3 on approaches with a stop or yield sign), then the earlier arrival, then the
   lower index.  The top-ranked approacher waits only for occupants, and occupants only for the
   vehicle ahead, so the rule cannot deadlock except behind a blocked exit.
4. The corridor check is the safety net behind it: a vehicle brakes for any body in its path; when
   two vehicles see each other, the one that sees the other nearer (it is ahead) goes on.
5. Deadlock breaker: an occupant is waited for while it moves (it will pass the conflict point), but
   a candidate standing at its line (front within 4 m, below 0.3 m/s) that only standing occupants
   hold stops waiting for them after 2 s of that mutual standstill and enters, the corridor check
   guarding it against their bodies. An occupant may stand for reasons the rule does not see (the
   ego, a left turner in the box, yielding to this very vehicle; a car waiting on a body in its
   path): as a driver at the line does after a moment, it then takes the free path past it.
   Moving occupants still block, so the breaker gives way again as soon as the occupant moves on,
   and so does one queued behind a standing leader (it moves off with its queue; entering past it
   would only fill the box).

Lane changes (random drivers, ``lane_changes=True``; :mod:`~services.simulator.world.lane_change`):
every 0.5 s each driver on a lane with a same-direction neighbour weighs MOBIL (Kesting, Treiber,
Helbing 2007) for both sides with its own politeness and threshold: its IDM acceleration behind the
new leader against the current one, plus the politeness-weighted gain of the old and new followers,
and the safety criterion on the new follower's braking (stricter for the ego); route-required
changes leave a lane that dead-ends.  Not within 20 m (plus the manoeuvre's length and braking
distance) of a junction, not below 3 m/s, one change per driver every few seconds, no two changes
near each other on a shared lane in one step, and a geometric check of the target slot against
every body (roads that overlap without a lane link).  The change itself switches the lane index
at once and decays the lateral offset with a smoothstep over the driver's 3-5 s, the heading
following the lateral rate, so the ground-truth pose is the true one throughout; while the body
still covers the old lane a *ghost* of it stays there, so followers in the old lane keep their
distance and the changer keeps its distance to the old leader.

Cyclists are a class of vehicles in the same arrays (``cyclist``): a bicycle box (1.8 x 0.6 x
1.7 m) on the same lane-graph routes, the same IDM leaders, lights, signs and junction rules, and in
every other vehicle's leader and corridor search like any body, so cars follow them at an IDM gap
(and may pass them by MOBIL where a road has a second same-direction lane).  What differs is per
rider: a desired speed of 3.5-6.5 m/s (capped by the lane limit) instead of a factor of the limit,
bicycle-like IDM parameters (:class:`CyclistRanges`), a place in the right part of the lane (``keep``
m right of the centre, 0.8-1.2 m, clamped so that the bike stays 0.2 m inside the lane edge, its
corridor shifted with it), and no lane changes.  Their random draws (parameters, routes, respawns)
come from a child generator (:func:`cyclist_rng`), so a run without cyclists is bit for bit the run
it was before cyclists existed, and adding cyclists leaves every car's and pedestrian's draws alone.

Scripted behaviours: ``parked`` (static, optional door zone that widens its box towards the traffic
side), ``red_light_runner`` (ignores lights, signs, yielding and the ego), ``hard_brake`` (at its
trigger brakes at ``decel`` to a stop, holds, then drives on), ``cut_in`` (at its trigger changes
into the adjacent lane over ``duration`` s) and ``waiting`` vehicles that stand still until
triggered, then set off at their launch speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from services.simulator.world.lane_change import LaneChangeParams, idm, mobil, neighbours
from services.simulator.world.lights import GREEN, OFF, RED, YELLOW, LightController
from services.simulator.world.network import LEFT, NO_SIGN, RIGHT, STOP_SIGN, LaneNetwork

NORMAL, PARKED, RED_RUNNER, HARD_BRAKE, CUT_IN = range(5)
BEHAVIOURS = {
    "drive": NORMAL,
    "parked": PARKED,
    "red_light_runner": RED_RUNNER,
    "hard_brake": HARD_BRAKE,
    "cut_in": CUT_IN,
}
K = 8
INF = math.inf
_HARD_STOP = 6.0
_EMERGENCY = 9.0
STANDING_V = 0.3  # m/s: an occupant slower than this stands (junction deadlock breaker, rule 5)
AT_LINE = 4.0  # m: a candidate's front this near its junction entry waits at the line
DEADLOCK_S = 2.0  # s of mutual standstill after which a waiting candidate no longer yields to standing occupants


@dataclass(frozen=True)
class DriverRanges:
    """Uniform ranges of the per-driver parameters of random NPCs."""

    speed_factor: tuple[float, float] = (0.75, 1.0)
    time_gap: tuple[float, float] = (1.0, 1.8)
    min_gap: tuple[float, float] = (1.5, 3.0)
    accel: tuple[float, float] = (1.5, 2.5)
    comfortable_decel: tuple[float, float] = (2.5, 3.5)
    wander: tuple[float, float] = (0.0, 0.15)
    wander_period: tuple[float, float] = (4.0, 10.0)


@dataclass(frozen=True)
class CyclistRanges:
    """Uniform ranges of the per-rider parameters of cyclists (random riders; scripted ones take the midpoints).

    Desired speeds as the scenario brief asks (urban riders, about 13-23 km/h); accelerations and
    decelerations of the order measured for urban cyclists (Twaddle & Grigoropoulos 2016, TRR 2587:
    mean accelerations below 1.5 m/s^2, comfortable decelerations around 1.5-2.5 m/s^2).
    """

    speed: tuple[float, float] = (3.5, 6.5)  # desired speed, m/s
    keep: tuple[float, float] = (0.8, 1.2)  # m right of the lane centre
    time_gap: tuple[float, float] = (1.0, 1.5)
    min_gap: tuple[float, float] = (1.0, 2.0)
    accel: tuple[float, float] = (0.8, 1.5)
    comfortable_decel: tuple[float, float] = (1.5, 2.5)
    wander: tuple[float, float] = (0.05, 0.2)
    wander_period: tuple[float, float] = (3.0, 6.0)


CYCLIST_SIZE = (1.8, 0.6, 1.7)  # bicycle with rider: length, width, height, m
CYCLIST_STREAM = 0xC7C1  # spawn key of the cyclists' child generators
KEEP_EDGE = 0.2  # m between a cyclist's side and the lane edge, at least


def cyclist_rng(rng: np.random.Generator, stream: int) -> np.random.Generator:
    """A child generator of ``rng``'s seed for the cyclists (``stream`` 0: spawns, 1: riders).

    Built from the seed sequence with a fixed spawn key, so it neither draws from ``rng`` nor
    advances its spawn counter: runs without cyclists keep every draw they had.
    """
    ss = rng.bit_generator.seed_seq
    return np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, CYCLIST_STREAM, stream)))


@dataclass
class VehicleSpec:
    """One vehicle to place: lane position, size, behaviour and its planned lanes after ``lane``."""

    id: str
    lane: int
    s: float
    v: float = 0.0
    d: float = 0.0
    length: float = 4.5
    width: float = 1.8
    height: float = 1.5
    behaviour: int = NORMAL
    speed: float | None = None
    waiting: bool = False
    launch_speed: float = 0.0
    decel: float = 6.0
    hold: float = 2.0
    side: int = 1
    duration: float = 2.5
    door: bool = False
    door_width: float = 0.9
    route: list[int] = field(default_factory=list)
    random_driver: bool = True
    cyclist: bool = False  # a bicycle (see module doc); ``d`` is then ignored when ``keep_right``
    keep_right: bool = True  # cyclists: ride in the right part of the lane (else at ``d``)


@dataclass
class EgoView:
    """What the NPCs know of the ego: box pose and motion, and where it is on the lane network."""

    x: float
    y: float
    yaw: float
    v: float
    length: float = 4.5
    width: float = 1.8
    lane: int = -1
    s: float = 0.0
    d: float = 0.0
    entry_lane: int = -1
    entry_dist: float = INF


def _smooth(f):
    f = np.clip(f, 0.0, 1.0)
    return f * f * (3.0 - 2.0 * f)


class Traffic:
    """The NPC vehicle population (see module doc)."""

    def __init__(
        self,
        net: LaneNetwork,
        rng: np.random.Generator,
        specs: list[VehicleSpec],
        *,
        ranges: DriverRanges | None = None,
        speed_cap: float | None = None,
        spawn_pool: np.ndarray | None = None,
        lane_changes: bool = False,
        lane_change: LaneChangeParams | None = None,
        cyclist_ranges: CyclistRanges | None = None,
    ) -> None:
        self.net = net
        self.spawn_pool = np.nonzero(net.spawnable[net.lane_of_sample])[0] if spawn_pool is None else spawn_pool
        self.rng = rng
        self.speed_cap = speed_cap if speed_cap is not None else INF
        ranges = ranges or DriverRanges()
        self.ranges = ranges
        n = len(specs)
        self.n = n
        self.ids = [sp.id for sp in specs]
        self._serial = 0
        f = lambda attr: np.array([getattr(sp, attr) for sp in specs], dtype=float)  # noqa: E731
        self.lane = np.array([sp.lane for sp in specs], dtype=np.int64)
        self.s = f("s")
        self.v = f("v")
        self.a = np.zeros(n)
        self.d_static = f("d")
        self.length = f("length")
        self.base_width = f("width")
        self.width = self.base_width.copy()
        self.height = f("height")
        self.behaviour = np.array([sp.behaviour for sp in specs], dtype=np.int64)
        self.fixed_speed = np.array([np.nan if sp.speed is None else sp.speed for sp in specs])
        self.waiting = np.array([sp.waiting for sp in specs], dtype=bool)
        self.launch_speed = f("launch_speed")
        self.parked = self.behaviour == PARKED
        self.ignore_rules = self.behaviour == RED_RUNNER
        self.decel = f("decel")
        self.hold_time = f("hold")
        self.side = f("side")
        self.duration = f("duration")
        self.door = np.array([sp.door for sp in specs], dtype=bool)
        self.door_width = f("door_width")
        self.cyclist = np.array([sp.cyclist for sp in specs], dtype=bool)
        # Cyclists draw from their own child generator (module doc), cars from ``rng`` as before.
        self.crng = cyclist_rng(rng, 1)
        cr = cyclist_ranges or CyclistRanges()
        self.cyclist_ranges = cr
        # Driver parameters: random drivers draw theirs in spec order, scripted ones take the midpoints.
        cols = ("speed_factor", "time_gap", "min_gap", "accel", "comfortable_decel", "wander", "wander_period")
        bike_cols = ("speed", "time_gap", "min_gap", "accel", "comfortable_decel", "wander", "wander_period", "keep")
        params = np.zeros((n, len(cols)))
        self.bike_speed = np.full(n, INF)  # desired speed of a cyclist, m/s (inf: a car)
        self.keep = np.full(n, np.nan)  # m right of the lane centre of a cyclist keeping right (nan: use d)
        for i, sp in enumerate(specs):
            if sp.cyclist:
                g = self.crng
                row = [g.uniform(*getattr(cr, c)) if sp.random_driver else 0.5 * sum(getattr(cr, c)) for c in bike_cols]
                self.bike_speed[i] = row[0]
                params[i] = [1.0, *row[1:7]]
                if sp.keep_right:
                    self.keep[i] = row[7]
                continue
            for c, name in enumerate(cols):
                lo, hi = getattr(ranges, name)
                params[i, c] = rng.uniform(lo, hi) if sp.random_driver else 0.5 * (lo + hi)
        self.factor, self.T, self.s0, self.amax, self.bcomf, amp, period = params.T
        self.wander_amp = np.where(self.parked, 0.0, amp)
        self.wander_w = 2.0 * np.pi / period
        self.wander_phase = np.array(
            [(self.crng if sp.cyclist else rng).uniform(0, 2 * np.pi) if sp.random_driver else 0.0 for sp in specs]
        )
        # Script state.
        self.braking = np.zeros(n, dtype=bool)
        self.brake_release = np.full(n, INF)
        self.lc_t0 = np.full(n, -INF)
        self.lc_d0 = np.zeros(n)
        self.door_open = np.zeros(n, dtype=bool)
        # MOBIL lane changes (random drivers only; their parameters come from a child generator, so
        # enabling them leaves every other draw of the run as it was).
        lcp = lane_change or LaneChangeParams()
        self.lcp = lcp
        random_driver = np.array([sp.random_driver for sp in specs], dtype=bool)
        self.lc_enabled = bool(lane_changes) & random_driver & (self.behaviour == NORMAL) & np.isnan(self.fixed_speed)
        self.lc_enabled &= ~self.cyclist
        sub = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])
        cars = ~self.cyclist
        n_cars = int(cars.sum())

        def per_car(lo: float, hi: float) -> np.ndarray:
            out = np.zeros(n)
            out[cars] = sub.uniform(lo, hi, n_cars)
            return out

        self.politeness = per_car(*lcp.politeness)
        self.lc_threshold = per_car(*lcp.threshold)
        self.duration = np.where(random_driver & cars, per_car(*lcp.duration), self.duration)
        self.lc_ready = per_car(0.0, lcp.cooldown)
        self.lc_from = np.full(n, -1, dtype=np.int64)
        self.lc_s_off = np.zeros(n)
        self.lc_shift = np.zeros(n)
        self.lane_changes = 0
        # Junction state.
        self.committed_lane = np.full(n, -1, dtype=np.int64)
        self.clear_lane = np.full(n, -1, dtype=np.int64)
        self.stop_done_lane = np.full(n, -1, dtype=np.int64)
        self.stop_timer = np.zeros(n)
        self.stall = np.zeros(n)  # s a candidate has stood at its line held only by standing occupants
        # Routes.
        self.queue: list[list[int]] = [list(sp.route) for sp in specs]
        self.R = np.full((n, K), -1, dtype=np.int64)
        self.RO = np.full((n, K), INF)
        for i in range(n):
            self._fill_route(i)
        # Padded per-lane tables (index -1, an empty route slot, hits the sentinel at the end).
        self.p_len = np.append(net.length, INF)
        self.p_junction = np.append(net.in_junction, False)
        self.p_turn_speed = np.append(net.turn_speed, INF)
        self.p_limit = np.append(net.speed_limit, INF)
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.yaw = np.zeros(n)
        self.d = self.d_static.copy()
        self.ego: EgoView | None = None
        self.respawns = 0
        self._pose(0.0)

    # --- routes -------------------------------------------------------------------------------

    def _next_lane(self, i: int, last: int) -> int:
        if last < 0:
            return -1
        q = self.queue[i]
        while q:
            nxt = q.pop(0)
            if nxt in self.net.successors[last]:
                return nxt
            q.clear()
        choices = self.net.good_successors[last]
        if not choices:
            return -1
        rng = self.crng if self.cyclist[i] else self.rng
        return choices[int(rng.integers(len(choices)))] if len(choices) > 1 else choices[0]

    def _fill_route(self, i: int) -> None:
        """Rebuild row i of the route table from its current lane."""
        self.R[i, :] = -1
        self.R[i, 0] = self.lane[i]
        for k in range(1, K):
            self.R[i, k] = self._next_lane(i, int(self.R[i, k - 1]))
        self._offsets(i)

    def _offsets(self, i: int) -> None:
        ro = np.full(K, INF)
        ro[0] = 0.0
        for k in range(1, K):
            if self.R[i, k] < 0:
                break
            ro[k] = ro[k - 1] + self.net.length[self.R[i, k - 1]]
        self.RO[i] = ro

    def _shift(self, i: int) -> None:
        self.R[i, :-1] = self.R[i, 1:]
        self.R[i, -1] = self._next_lane(i, int(self.R[i, -2]))
        self.lane[i] = self.R[i, 0]
        self._offsets(i)

    # --- scripted events ----------------------------------------------------------------------

    def index_of(self, actor_id: str) -> int:
        """Row of a vehicle by its id."""
        return self.ids.index(actor_id)

    def trigger(self, i: int, t: float, *, route_after: list[int] | None = None) -> None:
        """Fire vehicle i's scripted behaviour at sim time t."""
        b = int(self.behaviour[i])
        if self.waiting[i]:
            self.waiting[i] = False
            self.v[i] = self.launch_speed[i]
        if b == HARD_BRAKE:
            self.braking[i] = True
        elif b == PARKED and self.door[i]:
            self.door_open[i] = True
            side = 1.0 if self.d_static[i] <= 0 else -1.0
            self.width[i] = self.base_width[i] + self.door_width[i]
            self.d_static[i] += side * 0.5 * self.door_width[i]
        elif b == CUT_IN:
            self._cut_in(i, t, route_after)

    def _cut_in(self, i: int, t: float, route_after: list[int] | None) -> None:
        net = self.net
        target = net.adjacent(int(self.lane[i]), int(self.side[i]))
        if target is None:
            return
        s_new, lat = net.project(target, float(self.x[i]), float(self.y[i]))
        self.lane[i] = target
        self.s[i] = s_new
        self.lc_t0[i] = t
        self.lc_d0[i] = lat - self.d_static[i]
        self.queue[i] = list(route_after or [])
        self._fill_route(i)

    # --- the step -----------------------------------------------------------------------------

    def step(
        self,
        t: float,
        dt: float,
        ego: EgoView,
        lights: LightController,
        ped_x: np.ndarray,
        ped_y: np.ndarray,
    ) -> None:
        """Advance every vehicle by dt from sim time t, reacting to the ego, lights and pedestrians."""
        self.ego = ego
        if self.n == 0:
            return
        net = self.net
        n = self.n
        ar = np.arange(n)
        lane, s, v, L, W = self.lane, self.s, self.v, self.length, self.width
        R, RO = self.R, self.RO
        movable = ~self.parked & ~self.waiting

        # 1. Lane leader: nearest NPC or ego ahead on the route's lanes with overlapping lateral offset.
        # Bodies: the NPCs, the ego, then the ghosts of lane changers in the lane they are leaving.
        ghost = np.nonzero(self.lc_from >= 0)[0]
        g_lane = self.lc_from[ghost]
        g_s = np.clip(s[ghost] + self.lc_s_off[ghost], 0.0, net.length[np.maximum(g_lane, 0)])
        g_d = self.d[ghost] - self.lc_shift[ghost]
        o_lane = np.concatenate((lane, [ego.lane], g_lane))
        o_s = np.concatenate((s, [ego.s], g_s))
        o_v = np.concatenate((v, [ego.v], v[ghost]))
        o_len = np.concatenate((L, [ego.length], L[ghost]))
        o_w = np.concatenate((W, [ego.width], W[ghost]))
        o_d = np.concatenate((self.d, [ego.d], g_d))
        owner = np.concatenate((ar, [-1], ghost))
        # A lane changer looks for leaders in its new lane as if it were already in it.
        my_d = np.where(self.lc_from >= 0, self.d - self.lc_d0 * self._lc_left, self.d)
        # Bodies sorted by (lane, s); each route slot looks up the first two bodies past its start.
        key = o_lane * 1e5 + o_s
        order = np.argsort(key, kind="stable")
        skey = key[order]
        q = R * 1e5
        q[:, 0] += s
        q[:, 1:] -= 1.0
        pos = np.searchsorted(skey, q, side="right")
        m = len(o_lane)
        best = np.full((n, K), INF)
        best_j = np.zeros((n, K), dtype=np.int64)
        for c in (0, 1):
            idx = pos + c
            j = order[np.minimum(idx, m - 1)]
            ok = (idx < m) & (o_lane[j] == R) & (R >= 0) & (owner[j] != ar[:, None])
            ok &= np.abs(o_d[j] - my_d[:, None]) < 0.5 * (W[:, None] + o_w[j]) + 0.3
            dist = np.where(ok, RO + (o_s[j] - s[:, None]), INF)
            better = dist < best
            best = np.where(better, dist, best)
            best_j = np.where(better, j, best_j)
        kk = np.argmin(best, axis=1)
        lead_dist = best[ar, kk]
        lead = best_j[ar, kk]
        if len(ghost):
            # ... and still keeps its distance to the leader in the lane it is leaving.
            gq = g_lane * 1e5 + g_s
            gpos = np.searchsorted(skey, gq, side="right")
            for c in (0, 1):
                idx = gpos + c
                j = order[np.minimum(idx, m - 1)]
                ok = (idx < m) & (o_lane[j] == g_lane) & (owner[j] != ghost)
                ok &= np.abs(o_d[j] - g_d) < 0.5 * (W[ghost] + o_w[j]) + 0.3
                dist = np.where(ok, o_s[j] - g_s, INF)
                better = dist < lead_dist[ghost]
                lead_dist[ghost] = np.where(better, dist, lead_dist[ghost])
                lead[ghost] = np.where(better, j, lead[ghost])
        lead_gap = lead_dist - 0.5 * (L + o_len[lead])
        lead_v = np.where(np.isfinite(lead_dist), o_v[lead], 0.0)

        # 2. The next junction entry on each route.
        inj = self.p_junction[R]
        entry_mask = inj[:, 1:] & ~inj[:, :-1]
        has_entry = entry_mask.any(axis=1)
        ke = np.argmax(entry_mask, axis=1) + 1
        entry_lane = np.where(has_entry, R[ar, ke], -1)
        entry_dist = np.where(has_entry, RO[ar, ke] - s, INF)
        front = entry_dist - 0.5 * L
        on_conn = net.in_junction[lane]
        e_lane = np.maximum(entry_lane, 0)

        # 3. Lights and signs at that entry.
        light = np.where(has_entry, lights.lane_state(e_lane), OFF)
        sign = np.where(has_entry, net.sign[e_lane], NO_SIGN)
        v2 = v * v
        can_stop_hard = front > v2 / (2 * _HARD_STOP) - 0.5
        can_stop_comf = front > v2 / (2 * self.bcomf * 1.2)
        obey = ~self.ignore_rules & has_entry
        first = has_entry & (lead_dist > entry_dist)
        # A vehicle that waited at the line through green and yellow (a left turner held by oncoming
        # traffic) *clears* the junction on red: it then waits only for occupants, and occupies.
        waiting_at_line = first & (front < 3.0) & (v < 2.0)
        clearing = obey & (self.clear_lane == entry_lane) & (light == RED) & waiting_at_line
        stop_light = (
            obey
            & ~clearing
            & (((light == RED) & can_stop_hard) | ((light == YELLOW) & can_stop_comf & ~waiting_at_line))
        )
        stop_sign = obey & (sign == STOP_SIGN) & (self.stop_done_lane != entry_lane)
        at_line = stop_sign & (front < 4.0) & (v < 0.3)
        self.stop_timer = np.where(at_line, self.stop_timer + dt, 0.0)
        done = at_line & (self.stop_timer >= 1.0)
        self.stop_done_lane = np.where(done, entry_lane, self.stop_done_lane)
        stop_sign &= ~done
        held = stop_light | stop_sign
        # A vehicle committed on green that can still stop for the red gives its commitment up.
        self.committed_lane = np.where(stop_light & (self.committed_lane == entry_lane), -1, self.committed_lane)

        # 4. Junction permission (see module doc).
        committed = (self.committed_lane == entry_lane) & has_entry
        reach = np.maximum(30.0, 4.0 * v)
        candidate = has_entry & ~committed & (front < reach) & movable & ~self.ignore_rules
        # Do not block the box: enter only when there is room behind the leader beyond the connector.
        exit_dist = entry_dist + net.length[e_lane]
        lead_rear = lead_dist - 0.5 * o_len[lead]
        exit_ok = (lead_rear >= exit_dist + L + 1.0) | (lead_v > 3.0)
        approacher = candidate & ~held & first & exit_ok & ~clearing
        turn = net.turn[e_lane]
        rank = np.where(turn == LEFT, 1.0, np.where(turn == RIGHT, 2.0, 3.0)) - 3.0 * (sign != NO_SIGN)
        eta = np.maximum(front, 0.0) / np.maximum(v, 1.0)
        score = rank * 1000.0 - eta
        ego_conn = ego.lane >= 0 and bool(net.in_junction[ego.lane])
        ego_front = ego.entry_dist - 0.5 * ego.length
        ego_moving = ego.v > 1.0
        ego_commit = ego.entry_lane >= 0 and ego_moving and ego_front < ego.v * ego.v / 8.0 + 2.0
        # Occupants: vehicles on a connector, committed or clearing vehicles, and the ego.
        occ = on_conn | (committed & movable) | clearing | (has_entry & self.ignore_rules & (front < reach))
        occ_lane = np.where(on_conn, lane, entry_lane)
        occ_prog = np.where(on_conn, s, -entry_dist)
        oi = np.nonzero(occ)[0]
        oc_lane = occ_lane[oi]
        oc_prog = occ_prog[oi]
        oc_len = L[oi]
        oc_id = oi
        oc_clearing = clearing[oi] & ~on_conn[oi]
        # Standing occupants the deadlock breaker may pass (rule 5): not one queued behind a standing leader.
        queued = (lead_gap < self.s0 + 2.0) & (lead_v < STANDING_V)
        oc_still = (v < STANDING_V)[oi] & ~queued[oi]
        if ego_conn or ego_commit:
            oc_lane = np.append(oc_lane, ego.lane if ego_conn else ego.entry_lane)
            oc_prog = np.append(oc_prog, ego.s if ego_conn else -ego.entry_dist)
            oc_len = np.append(oc_len, ego.length)
            oc_id = np.append(oc_id, -1)
            oc_clearing = np.append(oc_clearing, False)
            oc_still = np.append(oc_still, ego.v < STANDING_V)
        ci = net.conn_of[e_lane]
        permitted = exit_ok.copy()
        blocker = np.full(n, -2, dtype=np.int64)
        cand = np.nonzero(candidate & ~held)[0]
        stalled = np.zeros(n, dtype=bool)
        if len(cand) and len(oc_id):
            cc = ci[cand][:, None]
            oc = net.conn_of[oc_lane][None, :]
            conf = net.conflict[cc, oc] & (oc_id[None, :] != cand[:, None])
            # Two clearing vehicles in conflict: the lower index goes first.
            conf &= ~(oc_clearing[None, :] & clearing[cand][:, None] & (oc_id[None, :] > cand[:, None]))
            cleared = (oc_prog - 0.5 * oc_len)[None, :] > net.clear[cc, oc]
            block = conf & ~cleared
            # Deadlock breaker (rule 5): a candidate standing at its line, held only by occupants that stand
            # too, stops waiting for the standing ones after DEADLOCK_S of that mutual standstill.
            still = oc_still[None, :]
            at_line = (v[cand] < STANDING_V) & (front[cand] < AT_LINE)
            stalled[cand] = at_line & block.any(axis=1) & ~(block & ~still).any(axis=1)
            block &= ~((self.stall[cand] >= DEADLOCK_S)[:, None] & still)
            permitted[cand] &= ~block.any(axis=1)
            blocker[cand] = np.where(block.any(axis=1), oc_id[np.argmax(block, axis=1)], blocker[cand])
        self.stall = np.where(stalled | ((self.stall >= DEADLOCK_S) & candidate & ~held), self.stall + dt, 0.0)
        ai = np.nonzero(approacher)[0]
        a_lane, a_score, a_id = entry_lane[ai], score[ai], ai
        ego_app = ego.entry_lane >= 0 and ego_moving and not ego_commit and ego_front < max(30.0, 4.0 * ego.v)
        if ego_app:
            et = int(net.turn[ego.entry_lane])
            erank = (1.0 if et == LEFT else 2.0 if et == RIGHT else 3.0) - 3.0 * (net.sign[ego.entry_lane] != NO_SIGN)
            a_lane = np.append(a_lane, ego.entry_lane)
            a_score = np.append(a_score, erank * 1000.0 - max(ego_front, 0.0) / max(ego.v, 1.0))
            a_id = np.append(a_id, -1)
        if len(cand) and len(a_id):
            cc = ci[cand][:, None]
            conf = net.conflict[cc, net.conn_of[a_lane][None, :]] & (a_id[None, :] != cand[:, None])
            conf &= ~clearing[cand][:, None]
            sc = score[cand][:, None]
            higher = (a_score[None, :] > sc) | ((a_score[None, :] == sc) & (a_id[None, :] < cand[:, None]))
            block = conf & higher
            permitted[cand] &= ~block.any(axis=1)
            blocker[cand] = np.where(block.any(axis=1), 1000 + a_id[np.argmax(block, axis=1)], blocker[cand])
        yield_stop = candidate & ~held & ~permitted & can_stop_hard
        commit_now = candidate & ~held & (permitted | ~can_stop_hard) & (front < v2 / (2 * self.bcomf) + 3.0)
        commit_now |= self.ignore_rules & has_entry & (front < reach)
        self.committed_lane = np.where(commit_now, entry_lane, self.committed_lane)
        latch = waiting_at_line & candidate & ~permitted & ((light == GREEN) | (light == YELLOW))
        self.clear_lane = np.where(latch, entry_lane, self.clear_lane)
        stop_gap = np.where(held | yield_stop, front - 1.0, INF)

        # 5. Corridor: bodies in the path swept by the route ahead.
        obs_gap, obs_v = self._corridor(ego, ped_x, ped_y)

        # 6. IDM with the most restrictive leader.
        desired = np.where(
            np.isnan(self.fixed_speed), np.minimum(self.p_limit[lane] * self.factor, self.bike_speed), self.fixed_speed
        )
        desired = np.minimum(desired, self.speed_cap)
        target = np.minimum(desired[:, None], self.p_turn_speed[R])
        ahead = np.maximum(RO - s[:, None], 0.0)
        ahead[:, 0] = 0.0
        v0 = np.min(np.sqrt(target * target + 2.0 * self.bcomf[:, None] * ahead), axis=1)
        v0 = np.maximum(v0, 0.5)
        free = self.amax * (1.0 - (v / v0) ** 4)
        free = np.maximum(free, -self.bcomf)
        gaps = np.stack((lead_gap, stop_gap, obs_gap), axis=1)
        vls = np.stack((lead_v, np.zeros(n), obs_v), axis=1)
        s0 = np.stack((self.s0, np.full(n, 0.5), self.s0), axis=1)
        dv = v[:, None] - vls
        sstar = s0 + np.maximum(
            0.0, v[:, None] * self.T[:, None] + v[:, None] * dv / (2.0 * np.sqrt(self.amax * self.bcomf))[:, None]
        )
        inter = np.where(np.isfinite(gaps), -self.amax[:, None] * (sstar / np.maximum(gaps, 0.1)) ** 2, 0.0)
        acc = free + inter.min(axis=1)
        # Standstill: close behind a standing leader (or at a stop line), stop instead of creeping on.
        standstill = ((gaps - s0 < 1.0) & (vls < 0.1)).any(axis=1) & (v < 0.6)
        acc = np.where(standstill, np.minimum(acc, -self.bcomf), acc)
        self.diag = {
            "lead_gap": lead_gap,
            "lead": lead,
            "stop_gap": stop_gap,
            "obs_gap": obs_gap,
            "held": held,
            "permitted": permitted,
            "blocker": blocker,
            "candidate": candidate,
            "entry_lane": entry_lane,
            "v0": v0,
        }
        acc = np.maximum(acc, -_EMERGENCY)
        changes = self._decide_lane_changes(t, dt, v0, lead_gap, lead_v, front, order, skey, o_lane, o_s, o_v, owner)
        # Scripted overrides.
        brk = self.braking
        if brk.any():
            acc = np.where(brk, -self.decel, acc)
            stopped = brk & (v + acc * dt <= 0.0) & ~np.isfinite(self.brake_release)
            self.brake_release = np.where(stopped, t + self.hold_time, self.brake_release)
            holding = brk & np.isfinite(self.brake_release)
            acc = np.where(holding, np.minimum(acc, -self.decel), acc)
            release = holding & (t >= self.brake_release)
            self.braking = brk & ~release
        acc = np.where(movable, acc, 0.0)

        # 7. Integrate and move along the lanes.
        v1 = np.maximum(v + acc * dt, 0.0)
        travel = np.where(v1 > 0.0, 0.5 * (v + v1) * dt, np.where(acc < 0, v2 / (2.0 * np.maximum(-acc, 1e-9)), 0.0))
        travel = np.minimum(travel, np.maximum(v, v1) * dt)
        self.a = np.where(movable, np.where(v1 > 0.0, acc, 0.0), 0.0)
        self.v = np.where(movable, v1, 0.0)
        self.s = s + np.where(movable, travel, 0.0)
        over = np.nonzero(self.s > net.length[self.lane])[0]
        for i in over:
            self._advance(int(i))
        if changes:
            self._start_lane_changes(changes, t + dt)
        self._pose(t + dt)

    # --- lane changes (MOBIL, see services/simulator/world/lane_change.py) ---------------------

    def _decide_lane_changes(self, t, dt, v0, lead_gap, lead_v, front, order, skey, o_lane, o_s, o_v, owner):
        """This step's MOBIL lane-change decisions: a list of (vehicle, current lane, target lane)."""
        if not self.lc_enabled.any():
            return []
        net, p, n = self.net, self.lcp, self.n
        lane, s, v, L = self.lane, self.s, self.v, self.length
        tick = round(t / dt)
        every = max(round(p.period / dt), 1)
        # Each driver decides every `period` s, staggered: this step, rows i with (tick + i) % every == 0.
        k = np.arange((-tick) % every, n, every)
        k = k[self.lc_enabled[k] & (t >= self.lc_ready[k])]
        if len(k) == 0:
            return []
        vk, lk, sk = v[k], lane[k], s[k]
        e = (
            ~self.waiting[k]
            & ~np.isfinite(self.lc_t0[k])
            & (vk >= p.min_speed)
            & (net.adj[lk] >= 0).any(axis=1)
            & (net.from_junction[lk] + sk - 0.5 * L[k] >= p.junction_clearance)
            & (front[k] >= p.junction_clearance + vk * self.duration[k] + vk * vk / (2.0 * self.bcomf[k]))
        )
        ei = k[e]
        if len(ei) == 0:
            return []
        # Per body: IDM parameters and desired speed (NPC rows, then the ego with mid parameters, then ghosts).
        ego = self.ego
        r = self.ranges
        mid = tuple(0.5 * (lo + hi) for lo, hi in (r.accel, r.comfortable_decel, r.min_gap, r.time_gap))
        ego_v = ego.v if ego is not None else 0.0
        own = np.maximum(owner, 0)
        is_ego = owner < 0
        b_par = tuple(
            np.where(is_ego, m, arr[own]) for m, arr in zip(mid, (self.amax, self.bcomf, self.s0, self.T), strict=True)
        )
        b_v0 = np.where(is_ego, max(ego_v, 1.0) * 1.2, v0[own])
        o_len = np.where(is_ego, ego.length if ego is not None else 4.5, L[own])
        # Old follower: the body right behind each candidate on its own lane.
        _, _, ofj, ofd = neighbours(order, skey, o_lane, o_s, lane[ei], s[ei], net.succ0, net.pred0, net.length)
        pairs_i, pairs_t, pairs_s, margins = [], [], [], []
        for c in (0, 1):
            tgt = net.adj[lane[ei], c]
            ok = tgt >= 0
            ci, tg = ei[ok], tgt[ok]
            if len(ci) == 0:
                continue
            st = s[ci] * net.length[tg] / net.length[lane[ci]]
            nl, nld, nf, nfd = neighbours(order, skey, o_lane, o_s, tg, st, net.succ0, net.pred0, net.length)
            half_c = 0.5 * L[ci]
            gap_l = nld - half_c - 0.5 * o_len[np.maximum(nl, 0)]
            gap_f = nfd - half_c - 0.5 * o_len[np.maximum(nf, 0)]
            fl = np.maximum(nf, 0)
            ll = np.maximum(nl, 0)
            of = ofj[ok]
            ofl = np.maximum(of, 0)
            gap_o = ofd[ok] - half_c - 0.5 * o_len[ofl]
            f_ego = (nf >= 0) & is_ego[fl]
            # Route-required: leave a lane that dead-ends for one that does not; never the reverse.
            here, there = net.looping[lane[ci]], net.looping[tg]
            bias = np.where(~here & there, -p.route_bias, np.where(here & ~there, p.route_bias, 0.0))
            margin, safe = mobil(
                v_c=v[ci],
                v0_c=v0[ci],
                par_c=(self.amax[ci], self.bcomf[ci], self.s0[ci], self.T[ci]),
                a_c=idm(
                    v[ci], v0[ci], lead_gap[ci], lead_v[ci], self.amax[ci], self.bcomf[ci], self.s0[ci], self.T[ci]
                ),
                gap_new_lead=gap_l,
                v_new_lead=np.where(nl >= 0, o_v[ll], 0.0),
                gap_new_follow=gap_f,
                v_new_follow=np.where(nf >= 0, o_v[fl], 0.0),
                v0_new_follow=b_v0[fl],
                par_new_follow=tuple(a[fl] for a in b_par),
                gap_follow_lead=np.where(nl >= 0, gap_f + L[ci] + gap_l, INF),
                gap_old_follow=gap_o,
                v_old_follow=np.where(of >= 0, o_v[ofl], 0.0),
                v0_old_follow=b_v0[ofl],
                par_old_follow=tuple(a[ofl] for a in b_par),
                gap_old_lead=lead_gap[ci],
                v_old_lead=lead_v[ci],
                length_c=L[ci],
                politeness=self.politeness[ci],
                threshold=self.lc_threshold[ci],
                bias=bias,
                safe_decel=np.where(f_ego, p.ego_safe_decel, p.safe_decel),
            )
            # The ego as the new follower also keeps a time gap; a changer never lands right behind it.
            safe &= ~f_ego | (gap_f >= 2.0 + p.ego_time_gap * ego_v)
            safe &= ~((nl >= 0) & is_ego[ll] & (gap_l < 2.0 + self.T[ci] * v[ci]))
            go = safe & (margin > 0.0)
            pairs_i.append(ci[go])
            pairs_t.append(tg[go])
            pairs_s.append(st[go])
            margins.append(margin[go])
        if not pairs_i:
            return []
        ci = np.concatenate(pairs_i)
        if len(ci) == 0:
            return []
        tg, st, mg = np.concatenate(pairs_t), np.concatenate(pairs_s), np.concatenate(margins)
        # Geometric check of the target slot against every body, whatever lane it is on (roads that
        # merge or overlap without a lane link, the ego between lanes): the slot from the changer's
        # front clearance ahead to the braking room of anyone behind must be empty.
        tx, ty, th, _ = net.lookup(tg, st)
        bx = np.append(self.x, ego.x if ego is not None else INF)
        by = np.append(self.y, ego.y if ego is not None else INF)
        byaw = np.append(self.yaw, ego.yaw if ego is not None else 0.0)
        bv = np.append(v, ego_v)
        bw = np.append(self.width, ego.width if ego is not None else 1.8)
        bl = np.append(L, ego.length if ego is not None else 4.5)
        ch, sh = np.cos(th)[:, None], np.sin(th)[:, None]
        dx, dy = bx[None, :] - tx[:, None], by[None, :] - ty[:, None]
        lon = dx * ch + dy * sh
        lat = np.abs(-dx * sh + dy * ch)
        same_way = np.cos(byaw[None, :] - th[:, None]) > 0.5
        closing = np.maximum(bv[None, :] - v[ci][:, None], 0.0)
        behind = 0.5 * (L[ci][:, None] + bl[None, :]) + 2.0 + bv[None, :] + closing**2 / (2.0 * p.safe_decel)
        ahead = 0.5 * (L[ci][:, None] + bl[None, :]) + 2.0 + 0.5 * v[ci][:, None]
        block = (lat < 0.5 * (bw[None, :] + self.width[ci][:, None]) + 0.4) & (lon > -behind) & (lon < ahead)
        block &= same_way | (np.abs(lon) < 0.5 * (L[ci][:, None] + bl[None, :]) + 1.0)
        block[np.arange(len(ci)), ci] = False
        free = ~block.any(axis=1)
        ci, tg, st, mg = ci[free], tg[free], st[free], mg[free]
        # One side per driver (the better one); no two changes this step near each other on a shared lane.
        taken: list[tuple[int, int, float]] = []
        out = []
        done: set[int] = set()
        for k in np.lexsort((ci, -mg)):
            i, j, sj = int(ci[k]), int(tg[k]), float(st[k])
            if i in done:
                continue
            li = int(lane[i])
            if any((a in (li, j) or b in (li, j)) and abs(sa - sj) < 30.0 for a, b, sa in taken):
                continue
            done.add(i)
            taken.append((li, j, sj))
            out.append((i, li, j))
        return sorted(out)

    def _start_lane_changes(self, changes, t: float) -> None:
        """Move each decided vehicle into its target lane at time t, keeping its pose (the offset then decays)."""
        net = self.net
        for i, from_lane, target in changes:
            if self.lane[i] != from_lane:  # it moved on to the next lane this step
                continue
            x, y, h, _ = net.pose(from_lane, float(self.s[i]))
            d = float(self.d[i])
            px, py = x - math.sin(h) * d, y + math.cos(h) * d
            s_new, lat = net.project(target, px, py)
            self.lc_from[i] = from_lane
            self.lc_s_off[i] = float(self.s[i]) - s_new
            self.lane[i] = target
            self.s[i] = s_new
            self.lc_t0[i] = t
            self.lc_d0[i] = lat - d
            self.lc_shift[i] = lat - d
            self.lc_ready[i] = t + self.duration[i] + self.lcp.cooldown
            self.committed_lane[i] = -1
            self.clear_lane[i] = -1
            self.stop_done_lane[i] = -1
            self.stop_timer[i] = 0.0
            self.queue[i] = []
            self._fill_route(i)
            self.lane_changes += 1

    def _advance(self, i: int) -> None:
        net = self.net
        while self.s[i] > net.length[self.lane[i]]:
            if self.R[i, 1] < 0:
                if self.behaviour[i] == NORMAL and not np.isfinite(self.fixed_speed[i]):
                    self._respawn(i)
                else:
                    self.s[i] = net.length[self.lane[i]]
                    self.v[i] = 0.0
                return
            self.s[i] -= net.length[self.lane[i]]
            self._shift(i)
            self.stop_timer[i] = 0.0
            self.lc_from[i] = -1

    def _respawn(self, i: int) -> None:
        """Recycle a vehicle that reached a dead end: a new id at a free spot away from the ego."""
        ego = self.ego
        ex, ey = (ego.x, ego.y) if ego is not None else (math.inf, math.inf)
        others = np.ones(self.n, dtype=bool)
        others[i] = False
        rng = self.crng if self.cyclist[i] else self.rng
        spot = pick_spawn(
            self.net,
            rng,
            self.spawn_pool,
            self.x[others],
            self.y[others],
            ex,
            ey,
            other_lane=self.lane[others],
            other_s=self.s[others],
            min_ego=60.0,
            spacing=20.0,
            clearance=10.0,
        )
        if spot is None:
            pool = np.nonzero(self.net.spawnable[self.net.lane_of_sample])[0]
            spot = pick_spawn(self.net, rng, pool, self.x[others], self.y[others], ex, ey, min_ego=60.0)
        if spot is None:
            self.s[i] = self.net.length[self.lane[i]]
            self.v[i] = 0.0
            return
        self._serial += 1
        self.respawns += 1
        self.ids[i] = f"{self.ids[i].split('#')[0]}#{self._serial}"
        self.lane[i], self.s[i] = spot
        self.v[i] = 0.5 * min(self.net.speed_limit[spot[0]] * self.factor[i], self.bike_speed[i], self.speed_cap)
        self.committed_lane[i] = -1
        self.stop_done_lane[i] = -1
        self.lc_t0[i], self.lc_d0[i], self.lc_from[i] = -INF, 0.0, -1
        self.queue[i] = []
        self._fill_route(i)
        x, y, h, _ = self.net.pose(spot[0], spot[1])
        self.x[i], self.y[i], self.yaw[i] = x, y, h

    def _corridor(self, ego: EgoView, ped_x: np.ndarray, ped_y: np.ndarray):
        """Gap to (and speed of) the nearest body inside each vehicle's path ahead."""
        net, n = self.net, self.n
        M = 10
        v, L, W = self.v, self.length, self.width
        step = np.clip((6.0 + 2.2 * v) / M, 1.0, 3.5)
        sig = step[:, None] * np.arange(M)[None, :]
        u = self.s[:, None] + sig
        k = np.sum(self.RO[:, None, 1:] <= u[:, :, None], axis=2)
        rows = np.arange(n)[:, None]
        lanes = self.R[rows, k]
        local = u - self.RO[rows, k]
        px, py, ph, _ = net.lookup(lanes.ravel(), local.ravel())
        px, py, ph = px.reshape(n, M), py.reshape(n, M), ph.reshape(n, M)
        if self.cyclist.any():  # a cyclist's path runs at its offset in the right part of the lane
            dc = np.where(self.cyclist, self.d, 0.0)[:, None]
            px, py = px - np.sin(ph) * dc, py + np.cos(ph) * dc
        # Obstacle circles: ego (3), NPCs (2 each, at the ends of the body), pedestrians (1 each).
        ce = math.cos(ego.yaw), math.sin(ego.yaw)
        off_e = np.array([-0.5 * ego.length + 0.5 * ego.width, 0.0, 0.5 * ego.length - 0.5 * ego.width])
        off_n = (0.5 * (L - W))[:, None] * np.array([-1.0, 1.0])[None, :]
        cy, sy = np.cos(self.yaw), np.sin(self.yaw)
        ox = np.concatenate((ego.x + ce[0] * off_e, (self.x[:, None] + cy[:, None] * off_n).ravel(), ped_x))
        oy = np.concatenate((ego.y + ce[1] * off_e, (self.y[:, None] + sy[:, None] * off_n).ravel(), ped_y))
        orad = np.concatenate((np.full(3, 0.5 * ego.width), np.repeat(0.5 * W, 2), np.full(len(ped_x), 0.35)))
        oyaw = np.concatenate((np.full(3, ego.yaw), np.repeat(self.yaw, 2), np.zeros(len(ped_x))))
        ov = np.concatenate((np.full(3, ego.v), np.repeat(v, 2), np.zeros(len(ped_x))))
        owner = np.concatenate((np.full(3, -1), np.repeat(np.arange(n), 2), np.full(len(ped_x), -2)))
        reach = step * M + 3.0
        dx = ox[None, :] - self.x[:, None]
        dy = oy[None, :] - self.y[:, None]
        ahead = dx * cy[:, None] + dy * sy[:, None] > -0.5 * L[:, None]
        near = (dx * dx + dy * dy < (reach * reach)[:, None]) & ahead & (owner[None, :] != np.arange(n)[:, None])
        # A red-light runner does not see the ego coming (that is the scenario).
        near[:, :3] &= ~self.ignore_rules[:, None]
        pi, pj = np.nonzero(near)
        gap = np.full(n, INF)
        speed = np.zeros(n)
        if len(pi) == 0:
            return gap, speed
        qx = ox[pj][:, None] - px[pi]
        qy = oy[pj][:, None] - py[pi]
        ch, sh = np.cos(ph[pi]), np.sin(ph[pi])
        lon = qx * ch + qy * sh
        lat = -qx * sh + qy * ch
        half = 0.5 * step[pi][:, None]
        thr = (0.5 * W[pi] + orad[pj] + 0.15)[:, None]
        along = sig[pi] + lon
        hit = (np.abs(lon) <= half + 1e-9) & (np.abs(lat) < thr) & (along > 0.0)
        val = np.where(hit, along, INF).min(axis=1)
        keep = np.isfinite(val)
        if not keep.any():
            return gap, speed
        pi, pj, val = pi[keep], pj[keep], val[keep]
        # Two vehicles in each other's path: the one that sees the other nearer (it is ahead) goes first.
        oj = owner[pj]
        npc = oj >= 0
        if npc.any():
            seen = np.full((n, n), INF)
            np.minimum.at(seen, (pi[npc], oj[npc]), val[npc])
            mine = seen[pi[npc], oj[npc]]
            theirs = seen[oj[npc], pi[npc]]
            mutual = np.zeros(len(pi), dtype=bool)
            mutual[npc] = np.isfinite(theirs) & ((mine < theirs) | ((mine == theirs) & (pi[npc] < oj[npc])))
            pi, pj, val = pi[~mutual], pj[~mutual], val[~mutual]
        if len(pi) == 0:
            return gap, speed
        order = np.lexsort((val, pi))
        pi, pj, val = pi[order], pj[order], val[order]
        firsts = np.unique(pi, return_index=True)[1]
        rows_i, cols_j, dist = pi[firsts], pj[firsts], val[firsts]
        gap[rows_i] = dist - 0.5 * L[rows_i] - orad[cols_j]
        rel = np.cos(oyaw[cols_j] - self.yaw[rows_i])
        speed[rows_i] = np.maximum(ov[cols_j] * rel, 0.0)
        return gap, speed

    def _pose(self, t: float) -> None:
        """Box-centre poses from (lane, s, d)."""
        if self.n == 0:
            return
        x, y, h, w = self.net.lookup(self.lane, self.s)
        base = self.d_static
        keep = np.isfinite(self.keep)
        if keep.any():
            # Cyclists keeping right: `keep` m right of the centre, but KEEP_EDGE inside the lane edge.
            room = np.maximum(0.5 * w - 0.5 * self.width - KEEP_EDGE - self.wander_amp, 0.0)
            base = np.where(keep, -np.minimum(np.where(keep, self.keep, 0.0), room), base)
        d = base + self.wander_amp * np.sin(self.wander_w * t + self.wander_phase)
        lc = np.isfinite(self.lc_t0)
        yaw = h
        self._lc_left = np.zeros(self.n)
        if lc.any():
            f = np.where(lc, (t - np.where(lc, self.lc_t0, 0.0)) / self.duration, 1.0)
            self._lc_left = np.where(lc, 1.0 - _smooth(f), 0.0)
            d = d + self.lc_d0 * self._lc_left
            rate = -self.lc_d0 * 6.0 * np.clip(f, 0, 1) * (1.0 - np.clip(f, 0, 1)) / self.duration
            yaw = h + np.where(lc & (f < 1.0), np.arctan2(rate, np.maximum(self.v, 1.0)), 0.0)
            ended = lc & (f >= 1.0)
            if ended.any():
                self.lc_t0[ended] = -INF
                self.lc_d0[ended] = 0.0
                self.lc_from[ended] = -1
                self._lc_left[ended] = 0.0
        self.d = d
        self.x = x - np.sin(h) * d
        self.y = y + np.cos(h) * d
        self.yaw = (yaw + np.pi) % (2 * np.pi) - np.pi


def pick_spawn(
    net: LaneNetwork,
    rng: np.random.Generator,
    samples: np.ndarray,
    other_x: np.ndarray,
    other_y: np.ndarray,
    ego_x: float,
    ego_y: float,
    *,
    other_lane: np.ndarray | None = None,
    other_s: np.ndarray | None = None,
    min_ego: float = 20.0,
    spacing: float = 12.0,
    clearance: float = 6.0,
    tries: int = 60,
) -> tuple[int, float] | None:
    """A random (lane, s) at one of the flat lane ``samples``, free and away from the ego.

    Free: ``clearance`` m (centre to centre) from every other body, and ``spacing`` m along the lane
    from others on the same lane (when ``other_lane``/``other_s`` are given); ``min_ego`` m from the ego.
    """
    if len(samples) == 0:
        return None
    for _ in range(tries):
        k = int(samples[int(rng.integers(len(samples)))])
        lane = int(net.lane_of_sample[k])
        s = float(net.D[k])
        if s < 3.0 or s > net.length[lane] - 3.0:
            continue
        x, y = float(net.X[k]), float(net.Y[k])
        if math.hypot(x - ego_x, y - ego_y) < min_ego:
            continue
        if len(other_x) and np.min((other_x - x) ** 2 + (other_y - y) ** 2) < clearance * clearance:
            continue
        if other_lane is not None and other_s is not None and len(other_lane):
            same = other_lane == lane
            if same.any() and np.min(np.abs(other_s[same] - s)) < spacing:
                continue
        return lane, s
    return None


def spawn_samples(net: LaneNetwork, centre_x: np.ndarray, centre_y: np.ndarray, radius: float, kind: str) -> np.ndarray:
    """Flat sample indices of spawnable driving lanes (kind "vehicle") or sidewalks within ``radius`` of any centre point."""
    lanes_ok = net.spawnable if kind == "vehicle" else net.kind == 1
    cand = np.nonzero(lanes_ok[net.lane_of_sample])[0]
    if len(cand) == 0 or len(centre_x) == 0:
        return cand
    tree = cKDTree(np.column_stack((centre_x, centre_y)))
    d, _ = tree.query(np.column_stack((net.X[cand], net.Y[cand])), distance_upper_bound=radius)
    return cand[np.isfinite(d)]
