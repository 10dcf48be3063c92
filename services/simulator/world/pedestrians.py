"""Pedestrians: walking along sidewalks, crossing at crosswalks, and scripted crossings.

Each pedestrian is a row of state arrays in one of four modes.  ``WALK``: on a sidewalk lane of the
map at ``(lane, s)``, moving along it in direction ``dir`` at a fixed lateral offset inside the
sidewalk (kept at least 0.3 m from its edges).  ``CROSS``: on a straight segment between waypoints
(a crosswalk's long axis, or a scripted path across the road: jaywalking, or stepping out from behind
a parked car).  ``WAIT``: standing until a scripted trigger fires.  ``STAND``: done, standing still.

At a sidewalk's end a walker continues onto the sidewalk joined there (ends within 1 m); where a
crosswalk lies within 6 m it crosses with its ``cross_prob`` (walking to the crosswalk's near end, over
its long axis, then onto the far sidewalk at its own offset, so it never jumps); at a dead end it
turns round.  Choices use the world's generator in pedestrian order.  Pedestrians do not react to
vehicles: the NPCs and the ego must give way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from services.simulator.world.network import LaneNetwork

WALK, CROSS, WAIT, STAND = range(4)
_EDGE = 0.3
_CROSS_RADIUS = 6.0


@dataclass
class PedestrianSpec:
    """One pedestrian: a sidewalk start (lane, s, dir, offset) or a standing start with a path to walk."""

    id: str
    x: float
    y: float
    speed: float = 1.3
    mode: int = WALK
    lane: int = -1
    s: float = 0.0
    dir: int = 1
    offset: float = 0.0
    path: list[tuple[float, float]] = field(default_factory=list)
    then_walk: bool = True
    cross_prob: float = 0.0
    length: float = 0.5
    width: float = 0.5
    height: float = 1.8


class Pedestrians:
    """The pedestrian population (see module doc)."""

    def __init__(self, net: LaneNetwork, rng: np.random.Generator, specs: list[PedestrianSpec]) -> None:
        self.net = net
        self.rng = rng
        n = len(specs)
        self.n = n
        self.ids = [sp.id for sp in specs]
        self.mode = np.array([sp.mode for sp in specs], dtype=np.int64)
        self.lane = np.array([max(sp.lane, 0) for sp in specs], dtype=np.int64)
        self.s = np.array([sp.s for sp in specs], dtype=float)
        self.dir = np.array([1.0 if sp.dir >= 0 else -1.0 for sp in specs])
        self.offset = np.array([sp.offset for sp in specs], dtype=float)
        self.speed = np.array([sp.speed for sp in specs], dtype=float)
        self.cross_prob = np.array([sp.cross_prob for sp in specs], dtype=float)
        self.length = np.array([sp.length for sp in specs], dtype=float)
        self.width = np.array([sp.width for sp in specs], dtype=float)
        self.height = np.array([sp.height for sp in specs], dtype=float)
        self.x = np.array([sp.x for sp in specs], dtype=float)
        self.y = np.array([sp.y for sp in specs], dtype=float)
        self.yaw = np.zeros(n)
        self.v = np.zeros(n)
        self.ax = self.x.copy()
        self.ay = self.y.copy()
        self.bx = self.x.copy()
        self.by = self.y.copy()
        self.u = np.zeros(n)
        self.seg = np.zeros(n)
        self.path: list[list[tuple[float, float]]] = [list(sp.path) for sp in specs]
        self.then_walk = [sp.then_walk for sp in specs]
        self.after: list[tuple[int, float, int] | None] = [None] * n
        for i, sp in enumerate(specs):
            if sp.mode == CROSS:
                self._next_segment(i)
            elif sp.mode in (WAIT, STAND) and sp.path:
                dx, dy = sp.path[0][0] - sp.x, sp.path[0][1] - sp.y
                self.yaw[i] = math.atan2(dy, dx)
        self._walk_pose()

    def index_of(self, ped_id: str) -> int:
        """Row of a pedestrian by id."""
        return self.ids.index(ped_id)

    def trigger(self, i: int) -> None:
        """Start a waiting pedestrian on its path."""
        if self.mode[i] == WAIT:
            self.mode[i] = CROSS
            self._next_segment(i)

    def _next_segment(self, i: int) -> None:
        """Start the next straight segment of pedestrian i's path, or finish it."""
        if not self.path[i]:
            self._finish(i)
            return
        bx, by = self.path[i].pop(0)
        self.ax[i], self.ay[i] = self.x[i], self.y[i]
        self.bx[i], self.by[i] = bx, by
        self.u[i] = 0.0
        self.seg[i] = math.hypot(bx - self.x[i], by - self.y[i])
        if self.seg[i] > 1e-6:
            self.yaw[i] = math.atan2(by - self.y[i], bx - self.x[i])
        self.mode[i] = CROSS

    def _finish(self, i: int) -> None:
        after = self.after[i]
        self.after[i] = None
        if after is None and self.then_walk[i]:
            hit = self.net.nearest_sidewalk(float(self.x[i]), float(self.y[i]), max_distance=1.5)
            if hit is not None:
                lane, s, _ = hit
                _, lat = self.net.project(lane, float(self.x[i]), float(self.y[i]))
                after = (lane, s, 1 if self.rng.random() < 0.5 else -1)
                self.offset[i] = lat
        if after is None:
            self.mode[i] = STAND
            return
        self.lane[i], self.s[i], d = after
        self.dir[i] = float(d)
        self.mode[i] = WALK

    def _sidewalk_point(self, lane: int, s: float, offset: float) -> tuple[float, float]:
        x, y, h, w = self.net.pose(lane, s)
        off = max(-(0.5 * w - _EDGE), min(0.5 * w - _EDGE, offset))
        return x - math.sin(h) * off, y + math.cos(h) * off

    def _end_of_sidewalk(self, i: int) -> None:
        """Walker i walked off its sidewalk's end: continue, cross or turn round."""
        net = self.net
        lane = int(self.lane[i])
        end = 1 if self.dir[i] > 0 else 0
        over = self.s[i] - net.length[lane] if end == 1 else -self.s[i]
        crossings = [
            (ci, which)
            for ci, which in net.sw_crossings.get((lane, end), [])
            if self._near_end(ci, which, i) <= _CROSS_RADIUS
        ]
        links = net.sw_links.get((lane, end), [])
        if crossings and self.rng.random() < self.cross_prob[i]:
            ci, which = crossings[int(self.rng.integers(len(crossings)))] if len(crossings) > 1 else crossings[0]
            c = net.crossings[ci]
            near = (c.ax, c.ay) if which == 0 else (c.bx, c.by)
            far = (c.bx, c.by) if which == 0 else (c.ax, c.ay)
            far_lane, far_s = (c.lane_b, c.s_b) if which == 0 else (c.lane_a, c.s_a)
            d = 1 if self.rng.random() < 0.5 else -1
            self.path[i] = [near, far, self._sidewalk_point(far_lane, far_s, float(self.offset[i]))]
            self.after[i] = (far_lane, far_s, d)
            self.s[i] = min(max(self.s[i], 0.0), net.length[lane])
            self._next_segment(i)
            return
        if links:
            nl, ne = links[int(self.rng.integers(len(links)))] if len(links) > 1 else links[0]
            self.lane[i] = nl
            if ne == 0:
                self.s[i], self.dir[i] = min(over, net.length[nl]), 1.0
            else:
                self.s[i], self.dir[i] = max(net.length[nl] - over, 0.0), -1.0
            return
        self.dir[i] = -self.dir[i]
        self.s[i] = min(max(self.s[i], 0.0), net.length[lane])

    def _near_end(self, ci: int, which: int, i: int) -> float:
        c = self.net.crossings[ci]
        px, py = (c.ax, c.ay) if which == 0 else (c.bx, c.by)
        return math.hypot(px - self.x[i], py - self.y[i])

    def step(self, dt: float) -> None:
        """Advance every pedestrian by dt."""
        if self.n == 0:
            return
        walk = self.mode == WALK
        cross = self.mode == CROSS
        self.s = np.where(walk, self.s + self.dir * self.speed * dt, self.s)
        self.u = np.where(cross, self.u + self.speed * dt, self.u)
        self.v = np.where(walk | cross, self.speed, 0.0)
        for i in np.nonzero(walk & ((self.s > self.net.length[self.lane]) | (self.s < 0.0)))[0]:
            self._end_of_sidewalk(int(i))
        cross = self.mode == CROSS
        f = np.where(cross, np.minimum(self.u / np.maximum(self.seg, 1e-9), 1.0), 0.0)
        self.x = np.where(cross, self.ax + f * (self.bx - self.ax), self.x)
        self.y = np.where(cross, self.ay + f * (self.by - self.ay), self.y)
        for i in np.nonzero(cross & (self.u >= self.seg))[0]:
            self._next_segment(int(i))
        self._walk_pose()

    def _walk_pose(self) -> None:
        walk = self.mode == WALK
        if not walk.any():
            return
        idx = np.nonzero(walk)[0]
        x, y, h, w = self.net.lookup(self.lane[idx], self.s[idx])
        lim = np.maximum(0.5 * w - _EDGE, 0.0)
        off = np.clip(self.offset[idx], -lim, lim)
        self.x[idx] = x - np.sin(h) * off
        self.y[idx] = y + np.cos(h) * off
        yaw = np.where(self.dir[idx] > 0, h, h + np.pi)
        self.yaw[idx] = (yaw + np.pi) % (2 * np.pi) - np.pi
