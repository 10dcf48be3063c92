"""Lane lateral profile and dense lane sampling (ASAM OpenDRIVE 1.6, chapter 9 "Lanes").

The lateral position t of every lane border follows from the road's
``<laneOffset>`` (shifts lane 0 off the reference line) and the lanes'
``<width>`` polynomials accumulated outward from lane 0: left lanes
(positive ids) grow towards +t, right lanes towards -t.  ``<border>`` records
give a lane's outer border t directly and are used only when a lane
has no width records, as the standard requires.

Sampling evaluates one shared s-grid per lane section, so lanes of a section
line up index-by-index (the router relies on this for lane changes).
Centreline heading is exact: for a curve offset by t(s) from a reference line
of heading h and curvature k, the tangent angle is h + atan2(dt/ds, 1 - k t).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from paas.maps.geometry import wrap_angle
from paas.maps.model import CubicRecord, Lane, LaneKey, LaneSection, Road, SpeedRecord


def eval_cubics(
    records: Sequence[CubicRecord], x: np.ndarray, pick: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise cubic value and derivative at ``x``; each record holds from its ``s`` on.

    ``pick`` (default ``x``) is the coordinate used to choose the record; a
    lane section's last sample passes a value just inside the section so that
    a record starting exactly at the next section does not apply early.
    Points before the first record use the first record; no records give zero.
    """
    x = np.asarray(x, dtype=float)
    if not records:
        return np.zeros_like(x), np.zeros_like(x)
    if len(records) == 1:
        r = records[0]
        ds = x - r.s
        return r.a + ds * (r.b + ds * (r.c + ds * r.d)), r.b + ds * (2.0 * r.c + 3.0 * r.d * ds)
    starts = np.array([r.s for r in records])
    coef = np.array([(r.a, r.b, r.c, r.d) for r in records])
    idx = np.searchsorted(starts, x if pick is None else pick, side="right") - 1
    idx = np.clip(idx, 0, len(records) - 1)
    ds = x - starts[idx]
    a, b, c, d = coef[idx].T
    return a + ds * (b + ds * (c + ds * d)), b + ds * (2.0 * c + 3.0 * d * ds)


def step_values(records: Sequence[SpeedRecord], x: np.ndarray, origin: float = 0.0) -> np.ndarray:
    """Piecewise-constant speed limit (m/s, NaN = unknown / no limit) at ``x``."""
    x = np.asarray(x, dtype=float)
    if not records:
        return np.full_like(x, np.nan)
    starts = np.array([origin + r.s for r in records])
    values = np.array([np.nan if r.max_mps is None else r.max_mps for r in records])
    idx = np.searchsorted(starts, x + 1e-9, side="right") - 1
    return np.where(idx >= 0, values[np.clip(idx, 0, None)], np.nan)


class LaneBorders(NamedTuple):
    """Inner and outer border t (and their ds-derivatives) of one lane along a grid."""

    t_inner: np.ndarray
    t_outer: np.ndarray
    dt_inner: np.ndarray
    dt_outer: np.ndarray


def section_borders(
    section: LaneSection, s: np.ndarray, offset: np.ndarray, d_offset: np.ndarray
) -> dict[int, LaneBorders]:
    """Border t of every non-centre lane of ``section`` at road coordinates ``s``.

    ``offset``/``d_offset`` are the laneOffset value and slope at ``s``.
    """
    ds = np.asarray(s, dtype=float) - section.s
    out: dict[int, LaneBorders] = {}
    for sign in (1, -1):
        t, dt = offset, d_offset
        lanes = sorted((l for l in section.lanes if l.id * sign > 0), key=lambda l: abs(l.id))
        for lane in lanes:
            if lane.widths or not lane.borders:
                w, dw = eval_cubics(lane.widths, ds)
                t_out, dt_out = t + sign * w, dt + sign * dw
            else:
                t_out, dt_out = eval_cubics(lane.borders, ds)
            out[lane.id] = LaneBorders(t, t_out, dt, dt_out)
            t, dt = t_out, dt_out
    return out


def lane_width(road: Road, key: LaneKey, s: np.ndarray | float) -> np.ndarray:
    """Exact width of lane ``key`` at road coordinate(s) ``s`` (``<width>``/``<border>``)."""
    section = road.sections[key.section]
    s_arr = np.atleast_1d(np.asarray(s, dtype=float))
    inside = np.clip(s_arr, section.s, max(section.s, section.s_end - 1e-6))
    offset, d_offset = eval_cubics(road.lane_offsets, s_arr, pick=inside)
    borders = section_borders(section, s_arr, offset, d_offset)
    if key.lane not in borders:
        raise KeyError(f"road {road.id} section {key.section} has no lane {key.lane}")
    b = borders[key.lane]
    return np.abs(b.t_outer - b.t_inner)


def drives_forward(lane: Lane, rule: str) -> bool:
    """True when traffic on ``lane`` moves along +s (lane id side and road ``@rule``).

    Right-hand traffic drives the right lanes (negative ids) along the
    reference line and the left lanes against it; left-hand traffic the
    opposite.  The 1.7 ``@direction="reversed"`` attribute flips this.
    """
    forward = lane.id < 0 if rule != "LHT" else lane.id > 0
    return not forward if lane.direction == "reversed" else forward


def section_grid(section: LaneSection, step: float) -> np.ndarray:
    """Evenly spaced road s values covering [section.s, section.s_end], spacing <= step."""
    n = max(2, math.ceil(section.length / step - 1e-9) + 1)
    return np.linspace(section.s, section.s_end, n)


@dataclass(frozen=True, eq=False)
class MapLane:
    """A sampled lane, all arrays in driving order (length N).

    ``s`` is the road coordinate of each sample (decreasing for lanes driven
    against the reference line); ``distance`` the arc length along the
    centreline from the lane's entry; ``heading`` the driving direction.
    ``left_boundary``/``right_boundary`` are (N, 2) border polylines as seen by
    a driver on the lane.  ``speed`` is the limit in m/s (NaN: unknown).
    """

    key: LaneKey
    type: str
    forward: bool
    bidirectional: bool
    junction: str
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    s: np.ndarray
    width: np.ndarray
    speed: np.ndarray
    distance: np.ndarray
    left_boundary: np.ndarray
    right_boundary: np.ndarray

    @property
    def length(self) -> float:
        """Centreline length in metres."""
        return float(self.distance[-1])

    @property
    def in_junction(self) -> bool:
        """True for lanes of junction connecting roads."""
        return self.junction != "-1"

    def width_at(self, s: float) -> float:
        """Width (linearly interpolated from the samples) at road coordinate s."""
        if self.forward:
            return float(np.interp(s, self.s, self.width))
        return float(np.interp(s, self.s[::-1], self.width[::-1]))


def sample_road(road: Road, step: float) -> list[MapLane]:
    """Sample every non-centre lane of ``road`` at spacing <= ``step`` metres (along s)."""
    grids = [section_grid(section, step) for section in road.sections]
    all_s = np.concatenate(grids)
    inside = np.concatenate([np.minimum(g, max(g[0], g[-1] - 1e-6)) for g in grids])
    ref = road.reference_line.evaluate(all_s)
    offset, d_offset = eval_cubics(road.lane_offsets, all_s, pick=inside)
    road_speed = step_values(road.speeds, inside)
    lanes: list[MapLane] = []
    start = 0
    for section, grid in zip(road.sections, grids, strict=True):
        sl = slice(start, start + len(grid))
        start += len(grid)
        xr, yr, hr, kr = ref.x[sl], ref.y[sl], ref.hdg[sl], ref.curvature[sl]
        nx, ny = -np.sin(hr), np.cos(hr)
        borders = section_borders(section, grid, offset[sl], d_offset[sl])
        for lane in section.lanes:
            if lane.id == 0:
                continue
            b = borders[lane.id]
            t = 0.5 * (b.t_inner + b.t_outer)
            dt = 0.5 * (b.dt_inner + b.dt_outer)
            heading = hr + np.arctan2(dt, 1.0 - kr * t)
            forward = drives_forward(lane, road.rule)
            speed = road_speed[sl]
            if lane.speeds:
                lane_speed = step_values(lane.speeds, grid, origin=section.s)
                speed = np.where(np.isnan(lane_speed), speed, lane_speed)
            t_hi, t_lo = (b.t_outer, b.t_inner) if lane.id > 0 else (b.t_inner, b.t_outer)
            hi = np.column_stack((xr + nx * t_hi, yr + ny * t_hi))
            lo = np.column_stack((xr + nx * t_lo, yr + ny * t_lo))
            arrays = [xr + nx * t, yr + ny * t, heading, grid, np.abs(b.t_outer - b.t_inner), speed]
            if forward:
                left, right = hi, lo
            else:
                arrays = [a[::-1] for a in arrays]
                arrays[2] = arrays[2] + np.pi
                left, right = lo[::-1], hi[::-1]
            x, y = arrays[0], arrays[1]
            distance = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))))
            lanes.append(
                MapLane(
                    key=LaneKey(road.id, section.index, lane.id),
                    type=lane.type,
                    forward=forward,
                    bidirectional=lane.type == "bidirectional" or lane.direction == "both",
                    junction=road.junction,
                    x=x,
                    y=y,
                    heading=wrap_angle(arrays[2]),
                    s=arrays[3],
                    width=arrays[4],
                    speed=arrays[5],
                    distance=distance,
                    left_boundary=left,
                    right_boundary=right,
                )
            )
    return lanes
