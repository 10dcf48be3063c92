"""The Frenet lattice planner (paper section II, Algorithm 1 lines 5-7), vectorised.

One call of `Planner.plan`:
  1. reference line and the ego's Frenet start state (stitched to the previous plan if close);
  2. obstacle hypotheses on the time grid; stop points, lead and merge gap projected on the path;
  3. the lattice: every active mode's longitudinal profiles x lateral offsets (lattice.py);
  4. all candidates x time steps at once: Frenet -> Cartesian, kinematic limits, road bounds,
     stop points, lead gap (constraints), 3-disk space-time collision (collision.py; contact with an
     obstacle already inside the ego's envelope at t = 0 is kept while it gets no closer, start_overlap.py), costs;
  5. the lowest total cost among feasible, collision-free candidates, else a stopping fallback. With
     options.collision_check = "lazy" the collision check of step 4 runs after the costs, on the feasible
     candidates in order of cost, until the cheapest collision-free one is certain (`_collide_lazy`: the
     same selection, fewer candidates checked).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from schemas.planner import CandidateInfo, PlanReply, PlanRequest, PlanStats, Trajectory
from services.planner.core import lattice, start_overlap
from services.planner.core import polynomials as poly
from services.planner.core.candidates import Candidates, combine
from services.planner.core.collision import check as collision_check
from services.planner.core.collision import disk_model
from services.planner.core.obstacles import Tracks, build_tracks, side_margins
from services.planner.core.params import PlannerParams, StyleParams, style_params
from services.planner.core.reference_line import STANDSTILL_SPEED, CartesianState, LineCache

LAZY_CHUNK = 48
"""Candidates per chunk of the lazy collision check (options.collision_check = "lazy")."""

REASON_ORDER = (
    "stop_point",
    "off_road",
    "lead_gap",
    "reversing",
    "speed",
    "accel",
    "lon_jerk",
    "lat_jerk",
    "curvature",
    "lat_accel",
)


class Planner:
    """Lattice planner; one instance serves any number of requests (from any thread).

    Its only state is a cache of reference lines (`line_cache` entries, 0 disables it): the line of
    a reference path is built once and reused while requests carry the same path, bit for bit.
    """

    def __init__(self, params: PlannerParams | None = None, *, line_cache: int = 8):
        self.params = params or PlannerParams()
        self.lines = LineCache(line_cache)

    # ------------------------------------------------------------------ entry
    def plan(self, req: PlanRequest, received: float | None = None) -> PlanReply:
        """Plan for a validated request. `received` is the perf_counter time of receipt."""
        t_start = received if received is not None else time.perf_counter()
        ctx = _Context(req, self.params, style_params(req.style), self.lines)
        reply = ctx.run()
        reply.stats.compute_ms = (time.perf_counter() - t_start) * 1e3
        reply.stats.deadline_ms = req.options.deadline_ms
        reply.stats.deadline_exceeded = reply.stats.compute_ms > req.options.deadline_ms
        return reply


class _Context:
    """Working state of one planning cycle."""

    def __init__(self, req: PlanRequest, p: PlannerParams, sp: StyleParams, lines: LineCache):
        self._t_mark = time.perf_counter()
        self.req, self.p, self.sp = req, p, sp
        o = req.options
        self.dt = o.dt
        self.K = round(o.horizon / o.dt) + 1
        self.t = o.dt * np.arange(self.K)
        self.horizons = sorted({min(max(T, o.dt), (self.K - 1) * o.dt) for T in o.horizons})
        ext = max(60.0, p.v_max * o.horizon * 1.2)
        self.ref = lines.get(req.reference_path.x, req.reference_path.y, extension=ext)
        self.ego_len, self.ego_wid = req.ego.length, req.ego.width
        self.ego_offsets, self.ego_radius = disk_model(self.ego_len, self.ego_wid, p.disks)
        self.stats = PlanStats()

    def _mark(self, stage: str) -> None:
        """Add the time since the previous mark to stats.stage_ms[stage]."""
        now = time.perf_counter()
        self.stats.stage_ms[stage] = self.stats.stage_ms.get(stage, 0.0) + (now - self._t_mark) * 1e3
        self._t_mark = now

    # ------------------------------------------------------------------ start state
    def _start_state(self) -> tuple[CartesianState, bool]:
        e, prev = self.req.ego, self.req.previous_trajectory
        kappa = e.kappa if e.kappa is not None else 0.0
        own = CartesianState(x=e.x, y=e.y, yaw=e.yaw, v=e.v, a=e.a, kappa=kappa)
        if prev is None or prev.stamp is None:
            return own, False
        tr = self.req.stamp - prev.stamp
        t = np.asarray(prev.t)
        if not (t[0] <= tr <= t[-1]):
            return own, False
        at = {f: float(np.interp(tr, t, getattr(prev, f))) for f in ("x", "y", "v", "a", "kappa")}
        yaw = float(np.interp(tr, t, np.unwrap(prev.yaw)))
        close = np.hypot(at["x"] - e.x, at["y"] - e.y) <= self.p.stitch_position_tolerance
        if close and abs(at["v"] - e.v) <= self.p.stitch_speed_tolerance:
            return CartesianState(
                x=at["x"], y=at["y"], yaw=yaw, v=max(at["v"], 0.0), a=at["a"], kappa=at["kappa"]
            ), True
        return own, False

    # ------------------------------------------------------------------ run
    def run(self) -> PlanReply:
        req, p, sp = self.req, self.p, self.sp
        start, stitched = self._start_state()
        self.start_cart = start
        fs = self.ref.to_frenet(start)
        st = lattice.Start(s=fs.s, s_dot=max(fs.s_dot, 0.0), s_ddot=fs.s_ddot, d=fs.d, d_dot=fs.d_dot, d_ddot=fs.d_ddot)
        self.st = st
        self.stats.stitched = stitched
        self._mark("reference_line")
        self.low_speed = start.v < p.low_speed
        self.tracks = build_tracks(
            req.obstacles,
            self.t,
            p_min=p.p_min,
            disks=p.disks,
            side_margins=side_margins(
                req.obstacles,
                (start.x, start.y, start.yaw),
                cyclist=p.cyclist_margin,
                vehicle=p.vehicle_margin,
                vehicle_speed=p.vehicle_margin_speed,
            ),
        )
        self._project_tracks()
        if p.ignore_followers:
            self.tracks = self._without_followers(self.tracks)
        ox, oy = float(start.x), float(start.y)
        self.origin = (ox, oy)
        self.ref_local = self.ref.view(ox, oy)
        self.tracks_local = dataclasses.replace(self.tracks, x=self.tracks.x - ox, y=self.tracks.y - oy)
        self._mark("obstacles")
        stop_s = self._active_stop()
        v_target = self._target_speed()
        offsets = self._lateral_offsets()
        lead = self._lead()
        lon = lattice.LonSet()
        dv = self._speed_step()
        lattice.velocity_keeping(lon, st, v_target, self.horizons, self._speed_offsets(v_target, stop_s), offsets)
        if stop_s is not None:
            lattice.stopping(
                lon, st, stop_s - 0.5 * self.ego_len, self._stop_horizons(stop_s), req.options.stop_offsets, offsets
            )
        if lead is not None:
            m, fn = lead
            dl = self.track_d[m, 0]
            half = 0.5 * (self.ego_wid + self.tracks.width[m])
            lat = offsets[np.abs(offsets - dl) < half]
            if lat.size == 0:
                lat = offsets[[int(np.argmin(np.abs(offsets - dl)))]]
            gap = sp.D0 + 0.5 * (self.ego_len + self.tracks.length[m])
            lattice.following(lon, st, fn, gap, sp.tau, self.horizons, req.options.stop_offsets, dv, lat)
            self.stats.lead_id = self.tracks.ids[int(self.tracks.obstacle[m])]
        if req.target_lane is not None:
            pv, fv, gpv, gfv = self._merge_gap()
            lattice.merging(
                lon,
                st,
                pv,
                fv,
                gpv,
                gfv,
                sp.tau,
                v_target,
                self.horizons,
                req.options.stop_offsets,
                dv,
                req.target_lane.d,
            )
        lon.finish()
        self._mark("lattice")
        return self._evaluate(lon, v_target, stop_s)

    # ------------------------------------------------------------------ inputs
    def _project_tracks(self):
        """Frenet (s, d) of every track sample near the path; far tracks get NaN."""
        tr = self.tracks
        M, K = tr.x.shape
        self.track_s = np.full((M, K), np.nan)
        self.track_d = np.full((M, K), np.nan)
        self.track_along = np.zeros(M, dtype=bool)
        if M == 0:
            return
        rx, ry = self.ref.table_x, self.ref.table_y
        pad = 30.0
        near = (
            (tr.x.max(1) >= rx.min() - pad)
            & (tr.x.min(1) <= rx.max() + pad)
            & (tr.y.max(1) >= ry.min() - pad)
            & (tr.y.min(1) <= ry.max() + pad)
        )
        self._window = max(self.st.s_dot, self.req.desired_speed) * self.p.lead_lookahead_time + 80.0
        # Every step of the vehicles' (and other non-pedestrian) tracks: lead, gap and merge rules use them over
        # the horizon. Pedestrians' only at t = 0 (corridor and follower tests); the rest of a pedestrian's
        # track on demand (`_along`, a pedestrian standing in the corridor as the lead). Each point is
        # projected on its own, so the split changes no number.
        walker = tr.kind == "pedestrian"
        full, first = np.flatnonzero(near & ~walker), np.flatnonzero(near & walker)
        self._projected = np.zeros(M, dtype=bool)
        self._projected[full] = True
        if full.size or first.size:
            qx = np.concatenate([tr.x[full].ravel(), tr.x[first, 0]])
            qy = np.concatenate([tr.y[full].ravel(), tr.y[first, 0]])
            s, d = self.ref.project(qx, qy, exact=False, s_hint=self.st.s, window=self._window)
            n = full.size * K
            self.track_s[full] = s[:n].reshape(full.size, K)
            self.track_d[full] = d[:n].reshape(full.size, K)
            self.track_s[first, 0] = s[n:]
            self.track_d[first, 0] = d[n:]
        # Same-direction (or stopped) tracks: candidates for lead and gap rules; oncoming and
        # crossing ones are left to the collision check.
        s0 = np.where(np.isfinite(self.track_s[:, 0]), self.track_s[:, 0], 0.0)
        rh = self.ref.heading_at(s0)
        speed0 = np.hypot(tr.x[:, 1] - tr.x[:, 0], tr.y[:, 1] - tr.y[:, 0]) / self.dt
        self.track_along = np.isfinite(self.track_s[:, 0]) & ((speed0 <= 0.5) | (np.cos(tr.yaw[:, 0] - rh) >= 0.5))

    def _without_followers(self, tracks: Tracks) -> Tracks:
        """Drop from the collision check the vehicles behind the ego in its own lane, moving its way.

        They follow the ego and keep their own gap (IDM in the simulator, the driver in reality); a
        constant-velocity guess of a follower closing in would otherwise make every candidate of a
        stopped ego collide. Their hypotheses become neither hard constraints nor risk; their ids are
        reported in stats.followers.
        """
        st = self.st
        s0, d0 = self.track_s[:, 0], self.track_d[:, 0]
        half = 0.5 * (self.ego_wid + tracks.width) + self.p.corridor_margin
        with np.errstate(invalid="ignore"):
            behind = s0 + 0.5 * tracks.length < st.s - 0.5 * self.ego_len + 0.5
            follower = self.track_along & behind & (np.abs(d0 - st.d) < half) & (tracks.kind != "pedestrian")
        self.stats.followers = sorted({str(tracks.ids[int(o)]) for o in tracks.obstacle[follower]})
        if not np.any(follower):
            return tracks
        return dataclasses.replace(
            tracks, hard=tracks.hard & ~follower, probability=np.where(follower, 0.0, tracks.probability)
        )

    def _active_stop(self) -> float | None:
        """Arc length of the nearest active stop point for the front bumper, or None."""
        p, st = self.p, self.st
        front = st.s + 0.5 * self.ego_len
        best = None
        for stop in self.req.stops:
            s, d = self.ref.project(stop.x, stop.y)
            s, d = float(s[0]), float(d[0])
            if abs(d) > p.stop_ignore_distance or s < front - p.stop_behind_tolerance:
                continue
            if stop.kind in ("yellow_light", "crosswalk"):
                dist = max(s - front, 0.0)
                need = st.s_dot**2 / (2.0 * dist) if dist > 1e-6 else (np.inf if st.s_dot > 0.1 else 0.0)
                if need > self.sp.a_brake_comfort:
                    continue  # cannot stop comfortably: proceed through yellow
            s = max(s, front)  # a stop slightly behind the bumper holds the ego where it is
            best = s if best is None else min(best, s)
        if best is not None:
            self.stats.active_stop = best - front
        return best

    def _speed_step(self) -> float:
        """Delta s' of the following and merging modes: the spacing of options.speed_offsets (paper: 1.38 m/s)."""
        offsets = sorted(set(self.req.options.speed_offsets))
        return float(np.min(np.diff(offsets))) if len(offsets) > 1 else 1.38

    def _speed_offsets(self, v_target: float, stop_s: float | None) -> list[float]:
        """Velocity-keeping speed offsets; with a stop ahead also two slow approach speeds (0.3 and 0.6 x
        the speed that can still brake comfortably to it), so a far stop can be approached from rest."""
        offsets = list(self.req.options.speed_offsets)
        if stop_s is None:
            return offsets
        dist = max(stop_s - (self.st.s + 0.5 * self.ego_len), 0.0)
        v_c = float(np.sqrt(2.0 * self.sp.a_brake_comfort * dist))
        floor = v_target + min(offsets)
        return offsets + [f * v_c - v_target for f in (0.3, 0.6) if f * v_c < floor]

    def _stop_horizons(self, stop_s: float) -> list[float]:
        """Terminal times of the stopping mode: the request's horizons plus 0.7-1.3 x the time a
        constant deceleration would take to stop at the point (short stops need short T)."""
        dist = max(stop_s - (self.st.s + 0.5 * self.ego_len), 0.0)
        horizons = set(self.horizons)
        if self.st.s_dot > 0.5:
            t_stop = 2.0 * dist / self.st.s_dot
            top = (self.K - 1) * self.dt
            horizons |= {round(min(max(f * t_stop, 3 * self.dt), top), 6) for f in (0.7, 0.85, 1.0, 1.15, 1.3)}
        return sorted(horizons)

    def _target_speed(self) -> float:
        """Desired speed capped by v_max and by the curvature ahead (with room to brake)."""
        p, sp, st = self.p, self.sp, self.st
        v = min(self.req.desired_speed, p.v_max)
        reach = max(st.s_dot, v) * self.req.options.horizon + 10.0
        ts = self.ref.table_s
        lo, hi = np.searchsorted(ts, st.s), np.searchsorted(ts, st.s + reach)
        if hi > lo:
            k = np.abs(self.ref.table_kappa[lo:hi])
            v_curve = np.sqrt(sp.a_lat_max / np.maximum(k, 1e-9))
            allowed = np.sqrt(v_curve**2 + 2.0 * sp.a_brake_comfort * np.maximum(ts[lo:hi] - st.s, 0.0))
            v = min(v, float(allowed.min()))
        return v

    def _lateral_offsets(self) -> np.ndarray:
        """Terminal offsets d_j where 1 - kappa d >= min_one_minus_kd ahead; d_0 added at low speed."""
        p, st = self.p, self.st
        d = np.asarray(self.req.options.lateral_offsets, dtype=float)
        if self.low_speed:
            d = np.unique(np.concatenate([d, [st.d]]))
        reach = max(st.s_dot, self.req.desired_speed) * self.req.options.horizon + 5.0
        ts = self.ref.table_s
        lo, hi = (
            np.searchsorted(ts, st.s),
            max(np.searchsorted(ts, st.s + reach), np.searchsorted(ts, st.s) + 1),
        )
        k = self.ref.table_kappa[lo:hi]
        ok = np.all(1.0 - k[None, :] * d[:, None] >= p.min_one_minus_kd, axis=1)
        self.stats.skipped_offsets = int(np.count_nonzero(~ok))
        return d[ok]

    def _along(self, m: int):
        """(s, s', s'') of track m at time T, by finite differences on the grid."""
        if not self._projected[m] and np.isfinite(self.track_s[m, 0]):  # a pedestrian's: every step now
            tr = self.tracks
            s, d = self.ref.project(tr.x[m], tr.y[m], exact=False, s_hint=self.st.s, window=self._window)
            self.track_s[m], self.track_d[m] = s, d
            self._projected[m] = True
        s = self.track_s[m]
        v = np.gradient(s, self.dt)
        a = np.clip(np.gradient(v, self.dt), -8.0, 4.0)

        def at(T):
            return np.interp(T, self.t, s), np.maximum(np.interp(T, self.t, v), 0.0), np.interp(T, self.t, a)

        return at

    def _best_tracks(self) -> np.ndarray:
        """Index of each obstacle's most likely track (M_obstacles,)."""
        tr = self.tracks
        order = np.lexsort((-tr.probability, tr.obstacle))
        first = np.ones(order.size, dtype=bool)
        first[1:] = tr.obstacle[order][1:] != tr.obstacle[order][:-1]
        return order[first]

    def _lead(self):
        """Nearest obstacle ahead in the ego's corridor, moving along the path (or stopped)."""
        tr, st = self.tracks, self.st
        if tr.count == 0:
            return None
        m = self._best_tracks()
        s0, d0 = self.track_s[m, 0], self.track_d[m, 0]
        half = 0.5 * (self.ego_wid + tr.width[m]) + self.p.corridor_margin
        reach = st.s + max(st.s_dot, self.req.desired_speed) * self.p.lead_lookahead_time + 30.0
        with np.errstate(invalid="ignore"):
            ok = self.track_along[m] & (s0 - 0.5 * tr.length[m] > st.s) & (s0 <= reach) & (np.abs(d0 - st.d) < half)
        if not np.any(ok):
            return None
        best = int(m[ok][np.argmin(s0[ok])])
        return best, self._along(best)

    def _merge_gap(self):
        """Nearest vehicles ahead (pv) and behind (fv) in the target lane, as callables of T."""
        tl, tr, st = self.req.target_lane, self.tracks, self.st
        pv = fv = None
        for m in self._best_tracks():
            s0, d0 = self.track_s[m, 0], self.track_d[m, 0]
            if not np.isfinite(s0) or abs(d0 - tl.d) >= 0.5 * tl.width or tr.kind[m] == "pedestrian":
                continue
            if s0 > st.s:
                pv = m if pv is None or s0 < self.track_s[pv, 0] else pv
            elif fv is None or s0 > self.track_s[fv, 0]:
                fv = m
        gap = self.sp.D0 + 0.5 * self.ego_len
        return (
            None if pv is None else self._along(pv),
            None if fv is None else self._along(fv),
            gap + (0.5 * tr.length[pv] if pv is not None else 0.0),
            gap + (0.5 * tr.length[fv] if fv is not None else 0.0),
        )

    # ------------------------------------------------------------------ evaluation
    def _evaluate(self, lon: lattice.LonSet, v_target: float, stop_s: float | None) -> PlanReply:
        req, p, sp, st, t = self.req, self.p, self.sp, self.st, self.t
        counts = np.fromiter((lat.size for lat in lon.lateral), dtype=np.intp, count=len(lon.lateral))
        cand_lon = np.repeat(np.arange(counts.size), counts)
        cand_d = np.concatenate(lon.lateral) if lon.lateral else np.zeros(0)
        N = cand_lon.size
        T = lon.T[cand_lon]
        self.stats.candidates = N
        self.stats.per_mode = _per_mode(lon.mode, counts)
        if N == 0:
            return self._fallback()
        # Longitudinal and lateral profiles, once per distinct polynomial.
        ls, lv, la, lj = poly.evaluate(lon.coef, lon.T, t)
        J_s = poly.jerk_integral(lon.coef, lon.T)[cand_lon]
        lat = None
        if not self.low_speed:
            # One quintic per distinct (d_j, T_i), on the grid of both.
            d_vals, d_idx = np.unique(cand_d, return_inverse=True)
            T_vals, T_idx = np.unique(T, return_inverse=True)
            inv = d_idx.ravel() * T_vals.size + T_idx.ravel()
            gd, gT = (q.ravel() for q in np.meshgrid(d_vals, T_vals, indexing="ij"))
            c = poly.quintic(st.d, st.d_dot, st.d_ddot, gd, 0.0, 0.0, gT)
            lat = (*poly.evaluate(c, gT, t), inv)
            J_d = poly.jerk_integral(c, gT)[inv]
        self._mark("profiles")
        # Every candidate x step at once: trajectories, constraint masks, collisions.
        lazy = req.options.collision_check == "lazy" and not req.options.return_candidates and p.k_risk >= 0.0
        r = self._evaluate_all(cand_lon, cand_d, T, (ls, lv, la, lj), lat, stop_s, check_collisions=not lazy)
        for k, ms in r.pop("_stage_ms").items():
            self.stats.stage_ms[k] = self.stats.stage_ms.get(k, 0.0) + ms
        rej = r["rej"]
        cands: Candidates = r["cands"]
        s_lon = r["s_lon"]
        x, y, v, a, kappa = cands.x, cands.y, cands.v, cands.a, cands.kappa
        if self.low_speed:
            J_d = r["J_d"]
        self._t_mark = time.perf_counter()
        feasible = ~np.logical_or.reduce([rej[k] for k in REASON_ORDER])
        tr = self.tracks
        vk = lon.velocity_keeping[cand_lon]
        dev = lon.deviation[cand_lon]
        c_lat_jerk, c_lon_jerk = sp.k_j * J_d, sp.k_j * J_s
        c_time = sp.k_t * T
        # Lateral offset is penalised from the lane the ego should end in: the target lane when one is given.
        d_goal = 0.0 if req.target_lane is None else req.target_lane.d
        c_off = sp.k_d * (cand_d - d_goal) ** 2
        c_dist = np.where(vk, 0.0, sp.k_s * dev)
        c_speed = np.where(vk, sp.k_v * dev, 0.0)
        mean_speed = ((s_lon[:, -1] - s_lon[:, 0]) / t[-1])[cand_lon]
        c_prog = np.where(vk, 0.0, sp.k_p * np.maximum(v_target - mean_speed, 0.0) ** 2)
        C_d = c_lat_jerk + c_time + c_off
        C_lon = c_lon_jerk + c_time + c_dist + c_speed + c_prog
        base = sp.k_lat * C_d + sp.k_lon * C_lon
        self._mark("costs")
        if lazy:
            hits = self._collide_lazy(cands, feasible, base)
            rej["collision"] = hits[:, tr.hard].any(axis=1) if tr.count else np.zeros(N, dtype=bool)
            self._mark("collision")
        else:
            hits = r["hits"]
        hard_hit = rej["collision"]
        risk = p.k_risk * (hits[:, ~tr.hard] * tr.probability[~tr.hard]).sum(axis=1) if tr.count else np.zeros(N)
        valid = feasible & ~hard_hit
        if lazy:
            valid &= self._checked
        total = base + risk
        # Stats.
        self.stats.feasible = int(np.count_nonzero(feasible))
        self.stats.collision_free = int(np.count_nonzero(valid))
        rejected = {r: c for r, c in ((r, int(np.count_nonzero(m))) for r, m in rej.items()) if c}
        rejected.update(self._collisions_per_obstacle(hits))
        self.stats.rejected = rejected
        candidates = None
        if req.options.return_candidates:
            modes = np.asarray(lon.mode, dtype=object)[cand_lon]
            candidates = self._candidate_infos(modes, T, cand_d, x, y, v, total, valid, rej)
        if not np.any(valid):
            reply = self._fallback()
            reply.candidates = candidates
            return reply
        i = int(np.flatnonzero(valid)[np.argmin(total[valid])])
        yaw_i = self._fill_standstill_yaw(cands.heading([i]), v[[i]])[0]
        traj = self._trajectory(x[i], y[i], yaw_i, v[i], a[i], kappa[i])
        cost = {
            "total": float(total[i]),
            "lateral": float(C_d[i]),
            "longitudinal": float(C_lon[i]),
            "lat_jerk": float(c_lat_jerk[i]),
            "lon_jerk": float(c_lon_jerk[i]),
            "time": float(2 * c_time[i]),
            "lat_offset": float(c_off[i]),
            "distance_deviation": float(c_dist[i]),
            "speed_deviation": float(c_speed[i]),
            "progress": float(c_prog[i]),
            "collision_risk": float(risk[i]),
        }
        self._mark("selection")
        return PlanReply(
            request_id=req.request_id,
            stamp=req.stamp,
            status="ok",
            mode=str(lon.mode[int(cand_lon[i])]),
            trajectory=traj,
            cost=cost,
            stats=self.stats,
            candidates=candidates,
        )

    def _collide_lazy(self, cands: Candidates, feasible: np.ndarray, base: np.ndarray) -> np.ndarray:
        """The collision matrix of the feasible candidates checked in order of cost until the cheapest collision-free
        one is certain; rows of the others stay False (`self._checked` says which rows were checked).

        Candidates are taken in chunks of LAZY_CHUNK in order of their cost without the risk term (`base`, ties by
        index); the risk term is >= 0, so once the next unchecked base cost exceeds the best total (base + risk)
        of a checked collision-free candidate, no unchecked one can be cheaper. The selection is exactly the full
        check's (same lowest total, same lowest index among equal totals); stats.collision_unchecked counts the
        feasible candidates never checked.
        """
        tr, N = self.tracks, base.size
        hits = np.zeros((N, tr.count), dtype=bool)
        self._checked = np.zeros(N, dtype=bool)
        cand = np.flatnonzero(feasible)
        if tr.count == 0 or not np.all(np.isfinite(base[cand])):  # nothing to check / no order to trust: check all
            hits[cand] = self._collide(cands, cand) if cand.size and tr.count else False
            self._checked[cand] = True
            return hits
        order = cand[np.lexsort((cand, base[cand]))]
        soft = ~tr.hard
        best_total, best_i = np.inf, -1
        for start in range(0, order.size, LAZY_CHUNK):
            if base[order[start]] > best_total:
                break
            rows = order[start : start + LAZY_CHUNK]
            h = self._collide(cands, rows)
            hits[rows] = h
            self._checked[rows] = True
            free = ~h[:, tr.hard].any(axis=1)
            if not np.any(free):
                continue
            total = base[rows] + self.p.k_risk * (h[:, soft] * tr.probability[soft]).sum(axis=1)
            for i, c in zip(rows[free].tolist(), total[free].tolist(), strict=True):
                if c < best_total or (c == best_total and i < best_i):
                    best_total, best_i = c, i
        self.stats.collision_unchecked = int(np.count_nonzero(feasible & ~self._checked))
        return hits

    def _collisions_per_obstacle(self, hits) -> dict:
        """{"collision:<id>": candidates hitting any hard hypothesis of that obstacle} (tracks are grouped by
        obstacle, in obstacle order)."""
        tr = self.tracks
        if not tr.count or not np.any(tr.hard):
            return {}
        owner = tr.obstacle[tr.hard]
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        hard_hits = hits[:, tr.hard]
        if starts.size < owner.size:  # some obstacle has several hard hypotheses
            hard_hits = np.logical_or.reduceat(hard_hits, starts, axis=1)
        per_obstacle = np.count_nonzero(hard_hits, axis=0)
        return {f"collision:{tr.ids[int(owner[j])]}": int(c) for j, c in zip(starts, per_obstacle, strict=True) if c}

    def _trajectory(self, x, y, yaw, v, a, kappa) -> Trajectory:
        """One candidate's rows as a wire trajectory in the map frame; t = 0 is exactly the start state."""
        ox, oy = self.origin
        c = self.start_cart
        cols = [np.asarray(q, dtype=float) for q in (x, y, yaw, v, a, kappa)]
        cols[0] = cols[0] + ox
        cols[1] = cols[1] + oy
        for col, v0 in zip(cols, (c.x, c.y, c.yaw, c.v, c.a, c.kappa), strict=True):
            col[0] = float(v0)
        return Trajectory(
            t=self.t.tolist(),
            x=cols[0].tolist(),
            y=cols[1].tolist(),
            yaw=cols[2].tolist(),
            v=cols[3].tolist(),
            a=cols[4].tolist(),
            kappa=cols[5].tolist(),
            stamp=self.req.stamp,
            stitched=self.stats.stitched,
        )

    def _evaluate_all(self, cand_lon, cand_d, T, lon_eval, lat, stop_s, check_collisions=True) -> dict:
        """Trajectories, constraint masks and collisions of every candidate, step and obstacle at once.

        The (candidates, steps) arrays are float32 with x, y relative to the start position (about
        1e-5 m resolution within a few hundred metres): half the memory traffic of float64. Terms of
        the longitudinal (lateral) profile alone are evaluated once per profile (candidates.py).
        """
        p, sp = self.p, self.sp
        t0 = time.perf_counter()
        f32 = np.float32
        s_l, sd_l, sdd_l, sddd_l = (q.astype(f32) for q in lon_eval)  # (P, K)
        out = {}
        if lat is None:
            s, sd, sdd, sddd = (q[cand_lon] for q in (s_l, sd_l, sdd_l, sddd_l))
            # s'^3 once per profile: float32 pow takes its slow path on a standing profile's ~1e-19 m/s
            sd3 = (sd_l**3)[cand_lon]
            d_q, dd_q, ddd_q, dddd_q, out["J_d"] = self._lateral_low_speed(cand_d, s, sd, sdd, sddd, sd3, T)
            cand_lat = np.arange(cand_lon.size)
        else:
            pd, pv_, pa, pj, cand_lat = lat
            d_q, dd_q, ddd_q, dddd_q = (q.astype(f32) for q in (pd, pv_, pa, pj))  # (Q, K)
        frame = self.ref_local.sample_frame(s_l)
        cands = combine(frame, sd_l, sdd_l, d_q, dd_q, ddd_q, cand_lon, cand_lat, lateral_per_candidate=lat is None)
        v, a, kappa = cands.v, cands.a, cands.kappa
        t1 = time.perf_counter()
        n = cand_lon.size
        rej = {}
        rej["lon_jerk"] = np.any(np.abs(sddd_l) > sp.j_max + 1e-9, axis=1)[cand_lon]
        rej["lat_jerk"] = np.any(np.abs(dddd_q) > sp.j_max + 1e-9, axis=1)[cand_lat]
        a_lim = max(sp.a_max, abs(float(self.start_cart.a)) + 1e-6)
        rej["accel"] = np.any(np.abs(a) > a_lim, axis=1)
        rej["reversing"] = np.any(sd_l < -0.01, axis=1)[cand_lon]
        rej["speed"] = np.any(v > p.v_max + 1e-6, axis=1)
        moving = v > 0.05
        k0 = abs(float(self.start_cart.kappa))
        rej["curvature"] = np.any(moving & (np.abs(kappa) > max(p.kappa_max, k0 + 1e-6)), axis=1)
        lat_acc = v * v * np.abs(kappa)
        lat0 = float(self.start_cart.v) ** 2 * k0
        rej["lat_accel"] = np.any(moving & (lat_acc > max(sp.a_lat_max, lat0 + 1e-6)), axis=1)
        rej["off_road"] = self._off_road(s_l, cand_lon, cands.d, cands.cos_rel, cands.sin_rel)
        if stop_s is not None:
            rej["stop_point"] = np.any(s_l + 0.5 * self.ego_len > stop_s + 0.05, axis=1)[cand_lon]
        else:
            rej["stop_point"] = np.zeros(n, dtype=bool)
        rej["lead_gap"] = self._lead_gap(s_l, sd_l, cand_lon, d_q, cand_lat)
        t2 = time.perf_counter()
        out["_stage_ms"] = {"trajectories": (t1 - t0) * 1e3, "constraints": (t2 - t1) * 1e3}
        out.update(cands=cands, s_lon=s_l, rej=rej)
        if check_collisions:
            hits = self._collide(cands, None)
            rej["collision"] = hits[:, self.tracks.hard].any(axis=1) if self.tracks.count else np.zeros(n, dtype=bool)
            out["hits"] = hits
            out["_stage_ms"]["collision"] = (time.perf_counter() - t2) * 1e3
        return out

    def _collide(self, cands: Candidates, rows: np.ndarray | None) -> np.ndarray:
        """Collision matrix (rows, tracks) of the candidates `rows` (None: all), start overlaps tolerated.

        Every row is checked on its own (collision.py's filters are sound, its exact test is per pair), so a
        subset's rows are exactly those of the full matrix."""
        x, y, v = cands.x, cands.y, cands.v
        cos_h, sin_h, cos_rel, sin_rel = cands.cos_h, cands.sin_h, cands.cos_rel, cands.sin_rel
        if rows is not None:
            x, y, v = x[rows], y[rows], v[rows]
            cos_h, sin_h, cos_rel, sin_rel = cos_h[rows], sin_h[rows], cos_rel[rows], sin_rel[rows]
        ego_cos = cos_h * cos_rel - sin_h * sin_rel
        ego_sin = sin_h * cos_rel + cos_h * sin_rel
        still = v <= STANDSTILL_SPEED
        sel = np.flatnonzero(still.any(axis=1))
        if sel.size:
            # At standstill the heading is the last heading of motion, not the direction of motion.
            yaw = self._fill_standstill_yaw(cands.heading(sel if rows is None else rows[sel]), v[sel])
            ec, es, m = ego_cos[sel], ego_sin[sel], still[sel]
            ec[m], es[m] = np.cos(yaw[m]), np.sin(yaw[m])
            ego_cos[sel], ego_sin[sel] = ec, es
        p = self.p
        hits = collision_check(
            x, y, None, self.ego_offsets, self.ego_radius, self.tracks_local, p.collision_margin, ego_cos, ego_sin
        )
        return self._tolerate_start_overlaps(hits, x, y, ego_cos, ego_sin, self.tracks_local, self.origin)

    def _tolerate_start_overlaps(self, hits, x, y, ego_cos, ego_sin, tracks, origin, report=True):
        """Clear contacts with obstacles already overlapping the ego at t = 0 that never deepen
        (start_overlap.py); report the overlapping obstacles and the tolerated candidates per obstacle."""
        c = self.start_cart
        hits, examined, q0, tolerated = start_overlap.tolerate(
            hits,
            x,
            y,
            ego_cos,
            ego_sin,
            self.ego_offsets,
            self.ego_radius,
            tracks,
            self.p.collision_margin,
            (float(c.x) - origin[0], float(c.y) - origin[1], float(c.yaw)),
            self.p.start_overlap_tolerance,
        )
        if not report or examined.size == 0:
            return hits
        touching = (q0 > 0.0) & (tracks.hard[examined] | (tracks.probability[examined] > 0.0))
        if np.any(touching):
            owner = tracks.obstacle[examined]
            owners = np.unique(owner[touching])
            kept = [np.count_nonzero(tolerated[:, owner == o].any(axis=1)) for o in owners]
            found = self.stats.start_overlaps  # summed over the chunks of a lazy check
            for o, k in zip(owners, kept, strict=True):
                found[str(tracks.ids[int(o)])] = found.get(str(tracks.ids[int(o)]), 0) + int(k)
        return hits

    def _lateral_low_speed(self, cand_d, s, sd, sdd, sddd, sd3, T):
        """Low-speed lateral motion d(s) (Werling): quintic in arc length over the distance travelled
        (`sd3` = sd**3, the same numbers computed once per longitudinal profile)."""
        st = self.st
        one_kd = 1.0 - float(self.ref.sample(st.s)[3]) * st.d
        dtheta = float(self.start_cart.yaw) - float(self.ref.sample(st.s)[2])
        dtheta = (dtheta + np.pi) % (2.0 * np.pi) - np.pi  # yaws come unwrapped (e.g. a stitched plan's)
        d_s0 = one_kd * np.tan(np.clip(dtheta, -1.2, 1.2))
        idx_T = np.clip(np.round(T / self.dt).astype(int), 0, self.K - 1)
        S = s[np.arange(s.shape[0]), idx_T] - st.s
        S_eff = np.maximum(S, 0.5)
        c = poly.quintic(st.d, d_s0, 0.0, cand_d, 0.0, 0.0, S_eff)
        sigma = np.clip(s - st.s, 0.0, None)
        d, d1, d2, d3 = _eval_per_row(c, S_eff, sigma)
        dd = d1 * sd
        ddd = d2 * sd**2 + d1 * sdd
        dddd = d3 * sd3 + 3.0 * d2 * sd * sdd + d1 * sddd
        J_d = np.sum(dddd[:, :-1] ** 2, axis=1) * self.dt
        return d, dd, ddd, dddd, J_d

    def _fill_standstill_yaw(self, yaw, v):
        """At standstill keep the last heading of motion (the ego's own heading before any motion)."""
        still = v <= STANDSTILL_SPEED
        if not np.any(still):
            return yaw
        yaw = yaw.copy()
        yaw[:, 0] = np.where(still[:, 0], float(self.start_cart.yaw), yaw[:, 0])
        idx = np.where(~still, np.arange(yaw.shape[1])[None, :], 0)
        idx[:, 0] = 0
        idx = np.maximum.accumulate(idx, axis=1)
        return np.take_along_axis(yaw, idx, axis=1)

    def _off_road(self, s_lon, cand_lon, d, cos_rel, sin_rel):
        """Any vehicle edge outside the road bounds (and not already so at t = 0)."""
        road = self.req.road
        ext = np.abs(0.5 * self.ego_len * sin_rel) + np.abs(0.5 * self.ego_wid * cos_rel)
        # Per-point bounds at each longitudinal profile's s (P, K), then per candidate: the same numbers as
        # interpolating at every candidate's s, for a fraction of the work.
        left, right = road.left, road.right
        if isinstance(left, list):
            left = self.ref.interpolate_per_point(left, s_lon)[cand_lon]
        if isinstance(right, list):
            right = self.ref.interpolate_per_point(right, s_lon)[cand_lon]
        over_l = d + ext - left
        over_r = right - (d - ext)
        tol_l = np.maximum(over_l[:, :1], 0.0) + 1e-3
        tol_r = np.maximum(over_r[:, :1], 0.0) + 1e-3
        slack = self.p.off_road_restart_slack
        if self.low_speed and slack > 0:
            # A slow ego at (or within `slack` of) an edge, its heading off the path, sweeps a corner further
            # out before it has turned back: the overlap may grow by `slack` there, or it can never move off.
            tol_l = np.where(over_l[:, :1] > -slack, tol_l + slack, tol_l)
            tol_r = np.where(over_r[:, :1] > -slack, tol_r + slack, tol_r)
        return np.any((over_l > tol_l) | (over_r > tol_r), axis=1)

    def _lead_gap(self, s_lon, sd_lon, cand_lon, d_lat, cand_lat):
        """Bumper gap to any same-direction obstacle ahead in the candidate's corridor >= D0 + tau s'.

        The rule binds candidates that end the horizon still in the obstacle's corridor (those that
        follow it); candidates that leave the corridor to pass are left to the collision check. The
        gap may dip at most `gap_tolerance` below the rule (or below its initial value, after a cut-in).

        The gap terms depend on the longitudinal profile alone (s_lon, sd_lon: (P, K)) and the
        corridor terms on the lateral one alone (d_lat: (Q, K)); both are evaluated per profile, as
        bit masks over the steps, and combined per candidate by a bitwise AND.
        """
        tr, sp = self.tracks, self.sp
        N = cand_lon.size
        out = np.zeros(N, dtype=bool)
        if tr.count == 0:
            return out
        st = self.st
        m = self._best_tracks()
        m = m[self.track_along[m] & (tr.kind[m] != "pedestrian") & (self.track_s[m, 0] >= st.s)]
        if m.size == 0:
            return out
        f32 = np.float32
        so, do = self.track_s[m], self.track_d[m]  # (L, K)
        half = (0.5 * (self.ego_wid + tr.width[m]) + self.p.corridor_margin).astype(f32)[:, None, None]
        front = (s_lon + 0.5 * self.ego_len).astype(f32)  # (P, K)
        need = (sp.D0 + sp.tau * sd_lon).astype(f32)
        gap = (so - 0.5 * tr.length[m][:, None]).astype(f32)[:, None, :] - front[None]  # (L, P, K)
        limit = np.minimum(need[None], gap[:, :1, :1]) - f32(self.p.gap_tolerance)
        behind = gap > (-0.5 * tr.length[m]).astype(f32)[:, None, None]
        too_close = behind & (gap < limit)  # (L, P, K)
        beside = np.abs(d_lat[None] - do.astype(f32)[:, None, :]) < half  # (L, Q, K)
        stays = beside[:, :, -1]  # still in the lead's corridor at the horizon: following, not passing
        lon_bits, lat_bits = _step_bits(too_close), _step_bits(beside)
        both = lon_bits[:, cand_lon] & lat_bits[:, cand_lat]  # (L, N, words)
        common = both.any(axis=2) if both.ndim == 3 else both != 0
        return (common & stays[:, cand_lat]).any(axis=0)

    def _candidate_infos(self, cand_mode, T, cand_d, x, y, v, total, valid, rej):
        reasons = np.full(total.size, None, dtype=object)
        for r in ("collision", *REASON_ORDER[::-1]):
            reasons[rej[r]] = r
        return [
            CandidateInfo(
                mode=str(cand_mode[i]),
                T=float(T[i]),
                d=float(cand_d[i]),
                x=(np.asarray(x[i], dtype=float) + self.origin[0]).tolist(),
                y=(np.asarray(y[i], dtype=float) + self.origin[1]).tolist(),
                v=np.asarray(v[i], dtype=float).tolist(),
                cost=float(total[i]),
                feasible=bool(valid[i]),
                reason=reasons[i],
            )
            for i in range(total.size)
        ]

    # ------------------------------------------------------------------ fallback
    def _fallback(self) -> PlanReply:
        """Brake along the current path curvature: comfortable, or emergency if that still collides."""
        req, p, sp, t = self.req, self.p, self.sp, self.t
        c = self.start_cart
        chosen = None
        for decel, jerk in ((sp.a_brake_comfort, sp.j_max), (p.a_emergency, p.j_emergency)):
            traj = _braking_rollout(c, t, decel, jerk)
            hits = collision_check(
                traj[0][None],
                traj[1][None],
                traj[2][None],
                self.ego_offsets,
                self.ego_radius,
                self.tracks,
                p.collision_margin,
            )
            hits = self._tolerate_start_overlaps(
                hits,
                traj[0][None],
                traj[1][None],
                np.cos(traj[2])[None],
                np.sin(traj[2])[None],
                self.tracks,
                (0.0, 0.0),
                report=False,
            )
            chosen = traj
            if not (self.tracks.count and np.any(hits[0, self.tracks.hard])):
                break
        x, y, yaw, v, a, kappa = chosen
        trajectory = Trajectory(
            t=t.tolist(),
            x=x.tolist(),
            y=y.tolist(),
            yaw=yaw.tolist(),
            v=v.tolist(),
            a=a.tolist(),
            kappa=kappa.tolist(),
            stamp=req.stamp,
            stitched=self.stats.stitched,
        )
        return PlanReply(
            request_id=req.request_id,
            stamp=req.stamp,
            status="fallback",
            mode="emergency_stop",
            trajectory=trajectory,
            cost={},
            stats=self.stats,
        )


def _per_mode(lon_modes: list, counts: np.ndarray) -> dict[str, int]:
    """Candidates per mode (sorted by name), from each longitudinal profile's mode and candidate count."""
    out: dict[str, int] = {}
    for mode, c in zip(lon_modes, counts.tolist(), strict=True):
        out[mode] = out.get(mode, 0) + c
    return {m: out[m] for m in sorted(out) if out[m]}


def _step_bits(mask: np.ndarray) -> np.ndarray:
    """A boolean (..., K) array as bit masks over K: (...) uint64 words when K <= 64, else (..., ceil(K / 8)) bytes."""
    packed = np.packbits(mask, axis=-1)
    if packed.shape[-1] > 8:
        return packed
    pad = np.zeros(packed.shape[:-1] + (8,), dtype=np.uint8)
    pad[..., : packed.shape[-1]] = packed
    return pad.view(np.uint64)[..., 0]


def _eval_per_row(c: np.ndarray, S: np.ndarray, sigma: np.ndarray):
    """Evaluate polynomials c (N, 6) at per-row arguments sigma (N, K), held constant past S."""
    u = np.minimum(sigma, S[:, None])
    past = sigma > S[:, None]
    c0, c1, c2, c3, c4, c5 = (c[:, k, None] for k in range(6))
    # Horner in place, each step the same operation as written out (a + u b = u b + a, exactly):
    #   pos = c0 + u (c1 + u (c2 + u (c3 + u (c4 + u c5))))
    #   d1 = c1 + u (2 c2 + u (3 c3 + u (4 c4 + (5 u) c5))),  d2 = 2 c2 + u (6 c3 + u (12 c4 + (20 u) c5)),
    #   d3 = 6 c3 + u (24 c4 + (60 u) c5)
    pos = _horner(u, u * c5, (c4, c3, c2, c1, c0))
    d1 = _horner(u, np.multiply(u, 5, dtype=u.dtype) * c5, (4 * c4, 3 * c3, 2 * c2, c1))
    d2 = _horner(u, np.multiply(u, 20, dtype=u.dtype) * c5, (12 * c4, 6 * c3, 2 * c2))
    d3 = _horner(u, np.multiply(u, 60, dtype=u.dtype) * c5, (24 * c4, 6 * c3))
    for q in (d1, d2, d3):
        np.copyto(q, 0.0, where=past)
    return pos, d1, d2, d3


def _horner(u: np.ndarray, acc: np.ndarray, coefficients) -> np.ndarray:
    """acc -> k0 + u (k1 + u (... + acc)) for coefficients (k_{n-1}, ..., k0), in place on `acc`."""
    *inner, last = coefficients
    for k in inner:
        acc += k
        acc *= u
    acc += last
    return acc


def _braking_rollout(c: CartesianState, t: np.ndarray, decel: float, jerk: float):
    """Jerk-limited braking to standstill keeping the current curvature: (x, y, yaw, v, a, kappa)."""
    sub = 10
    tf = np.linspace(0.0, t[-1], (t.size - 1) * sub + 1)
    h = tf[1] - tf[0]
    a0 = min(float(c.a), 0.0)
    acc = np.maximum(a0 - jerk * tf, -decel)
    v = np.maximum(float(c.v) + np.concatenate([[0.0], np.cumsum(0.5 * (acc[1:] + acc[:-1]) * h)]), 0.0)
    acc = np.where(v > 0.0, acc, 0.0)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * h)])
    k = float(c.kappa)
    yaw = float(c.yaw) + k * dist
    if abs(k) > 1e-9:
        x = float(c.x) + (np.sin(yaw) - np.sin(float(c.yaw))) / k
        y = float(c.y) - (np.cos(yaw) - np.cos(float(c.yaw))) / k
    else:
        x = float(c.x) + dist * np.cos(yaw)
        y = float(c.y) + dist * np.sin(yaw)
    sel = slice(None, None, sub)
    return x[sel], y[sel], yaw[sel], v[sel], acc[sel], np.full(t.size, k)


__all__ = ["Planner", "Tracks"]
