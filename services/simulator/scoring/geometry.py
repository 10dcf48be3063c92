"""Planar geometry for the scorer: oriented boxes, segment crossings, the route polyline.

Everything is in the map frame (x east, y north, yaw counter-clockwise from +x, metres,
radians; see schemas/FRAMES.md).  Pure functions on floats plus one numpy-backed class,
:class:`RoutePath`, that projects the ego onto the route inside a moving window.
"""

from __future__ import annotations

import math

import numpy as np

Point = tuple[float, float]


def box_corners(x: float, y: float, yaw: float, length: float, width: float) -> list[Point]:
    """Corners of the length x width rectangle centred at (x, y) and turned by ``yaw``, counter-clockwise."""
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    return [(x + c * u - s * v, y + s * u + c * v) for u, v in ((hl, -hw), (hl, hw), (-hl, hw), (-hl, -hw))]


def _project(corners: list[Point], ax: float, ay: float) -> tuple[float, float]:
    dots = [px * ax + py * ay for px, py in corners]
    return min(dots), max(dots)


def boxes_overlap(a: list[Point], b: list[Point]) -> bool:
    """Exact separating-axis test for two rectangles given by their corners (touching counts).

    Two convex polygons are disjoint iff their projections are disjoint on some edge
    normal of either; a rectangle has two distinct normals, so four axes decide it.
    """
    for corners in (a, b):
        for i in (0, 1):
            (x0, y0), (x1, y1) = corners[i], corners[i + 1]
            ax, ay = y0 - y1, x1 - x0  # normal of edge i
            lo_a, hi_a = _project(a, ax, ay)
            lo_b, hi_b = _project(b, ax, ay)
            if hi_a < lo_b or hi_b < lo_a:
                return False
    return True


def _orient(p: Point, q: Point, r: Point) -> float:
    return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])


def _on_segment(p: Point, q: Point, r: Point) -> bool:
    """r lies in the bounding box of p-q (used once r is known to be collinear)."""
    return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])


def segments_intersect(p1: Point, p2: Point, q1: Point, q2: Point) -> bool:
    """True when the closed segments p1-p2 and q1-q2 share a point (shapely's non-empty intersection)."""
    d1, d2 = _orient(q1, q2, p1), _orient(q1, q2, p2)
    d3, d4 = _orient(p1, p2, q1), _orient(p1, p2, q2)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return (
        (d1 == 0 and _on_segment(q1, q2, p1))
        or (d2 == 0 and _on_segment(q1, q2, p2))
        or (d3 == 0 and _on_segment(p1, p2, q1))
        or (d4 == 0 and _on_segment(p1, p2, q2))
    )


def point_in_box_axis_aligned(px: float, py: float, cx: float, cy: float, ex: float, ey: float) -> bool:
    """Strictly inside the axis-aligned box centre (cx, cy), half-extents (ex, ey).

    This is ``RunningStopTest.point_inside_boundingbox`` of scenario_runner (Leaderboard 1.0):
    it ignores the box rotation and uses strict inequalities.
    """
    return cx - ex < px < cx + ex and cy - ey < py < cy + ey


def angle_deg_mod360(a: float, b: float) -> float:
    """(a - b) in degrees, wrapped to [0, 360) as scenario_runner's ``(yaw_a - yaw_b) % 360``."""
    return math.degrees(a - b) % 360.0


class RoutePath:
    """The route polyline with arc length, and windowed projection onto it.

    The Leaderboard tracks route progress with an index that only moves forward through
    a small window of upcoming route waypoints (RouteCompletionTest, InRouteTest,
    OutsideRouteLanesTest); :meth:`project` is the continuous version of that: the
    closest point of the polyline restricted to arc lengths [s_lo, s_hi].
    """

    def __init__(self, x: list[float] | np.ndarray, y: list[float] | np.ndarray) -> None:
        self.x = np.asarray(x, dtype=float)
        self.y = np.asarray(y, dtype=float)
        if self.x.shape != self.y.shape or self.x.ndim != 1 or len(self.x) == 0:
            raise ValueError("route needs matching, non-empty x and y")
        seg = np.hypot(np.diff(self.x), np.diff(self.y))
        self.s = np.concatenate(([0.0], np.cumsum(seg)))

    @property
    def length(self) -> float:
        """Polyline length, m (the Leaderboard's route length: sum of point-to-point distances)."""
        return float(self.s[-1])

    @property
    def end(self) -> Point:
        """Last route point (the Leaderboard's ``target``)."""
        return float(self.x[-1]), float(self.y[-1])

    def point_at(self, s: float) -> tuple[float, float, float]:
        """(x, y, heading) at arc length s (clamped), heading of the segment containing s."""
        if len(self.x) == 1:
            return float(self.x[0]), float(self.y[0]), 0.0
        s = min(max(s, 0.0), self.length)
        i = int(min(max(np.searchsorted(self.s, s, side="right") - 1, 0), len(self.x) - 2))
        ds = self.s[i + 1] - self.s[i]
        f = 0.0 if ds <= 0 else (s - self.s[i]) / ds
        x = self.x[i] + f * (self.x[i + 1] - self.x[i])
        y = self.y[i] + f * (self.y[i + 1] - self.y[i])
        return float(x), float(y), math.atan2(self.y[i + 1] - self.y[i], self.x[i + 1] - self.x[i])

    def project(self, px: float, py: float, s_lo: float, s_hi: float) -> tuple[float, float]:
        """(s, distance) of the point of the polyline closest to (px, py) with s in [s_lo, s_hi].

        Ties go to the larger s (InRouteTest keeps the last of equally close waypoints).
        """
        if len(self.x) == 1:
            return 0.0, math.hypot(px - self.x[0], py - self.y[0])
        s_lo = min(max(s_lo, 0.0), self.length)
        s_hi = min(max(s_hi, s_lo), self.length)
        i0 = int(min(max(np.searchsorted(self.s, s_lo, side="right") - 1, 0), len(self.x) - 2))
        i1 = int(min(max(np.searchsorted(self.s, s_hi, side="left"), i0 + 1), len(self.x) - 1))
        ax, ay = self.x[i0:i1], self.y[i0:i1]
        dx, dy = self.x[i0 + 1 : i1 + 1] - ax, self.y[i0 + 1 : i1 + 1] - ay
        s0, seg = self.s[i0:i1], self.s[i0 + 1 : i1 + 1] - self.s[i0:i1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(seg > 0, ((px - ax) * dx + (py - ay) * dy) / (seg * seg), 0.0)
            t_lo = np.where(seg > 0, (s_lo - s0) / seg, 0.0)
            t_hi = np.where(seg > 0, (s_hi - s0) / seg, 0.0)
        t = np.clip(t, np.clip(t_lo, 0.0, 1.0), np.clip(t_hi, 0.0, 1.0))
        dist = np.hypot(ax + t * dx - px, ay + t * dy - py)
        best = float(dist.min())
        j = int(np.flatnonzero(dist <= best + 1e-9)[-1])
        return float(s0[j] + t[j] * seg[j]), float(dist[j])


def box_overlaps_many(box: list[Point], x, y, yaw, length, width) -> np.ndarray:
    """Separating-axis test of one rectangle (its corners) against many oriented boxes at once.

    The same test as :func:`boxes_overlap` (touching counts), vectorised over the boxes: every pair is
    checked on the rectangle's two edge normals and each box's two axes.
    """
    x, y, yaw, length, width = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, yaw, length, width))
    a = np.asarray(box, dtype=float)  # (4, 2)
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    u = np.array([1.0, 1.0, -1.0, -1.0])
    v = np.array([-1.0, 1.0, 1.0, -1.0])
    bx = x[:, None] + c[:, None] * (hl[:, None] * u) - s[:, None] * (hw[:, None] * v)  # (n, 4)
    by = y[:, None] + s[:, None] * (hl[:, None] * u) + c[:, None] * (hw[:, None] * v)
    e0, e1 = a[1] - a[0], a[2] - a[1]
    axes_x = np.column_stack((np.full(len(x), -e0[1]), np.full(len(x), -e1[1]), c, -s))  # (n, 4 axes)
    axes_y = np.column_stack((np.full(len(x), e0[0]), np.full(len(x), e1[0]), s, c))
    pa = a[None, None, :, 0] * axes_x[:, :, None] + a[None, None, :, 1] * axes_y[:, :, None]  # (n, axes, 4)
    pb = bx[:, None, :] * axes_x[:, :, None] + by[:, None, :] * axes_y[:, :, None]
    separated = (pa.max(axis=2) < pb.min(axis=2)) | (pb.max(axis=2) < pa.min(axis=2))
    return ~separated.any(axis=1)
