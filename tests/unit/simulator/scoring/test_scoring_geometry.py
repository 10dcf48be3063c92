"""Geometry of the scorer: exact box overlap (SAT), segment crossing, windowed route projection."""

from __future__ import annotations

import math

import pytest

from services.simulator.scoring.geometry import (
    RoutePath,
    angle_deg_mod360,
    box_corners,
    boxes_overlap,
    point_in_box_axis_aligned,
    segments_intersect,
)


def test_box_corners_of_a_turned_box():
    corners = box_corners(1.0, 2.0, math.pi / 2, 4.0, 2.0)
    # Length 4 along +y after a quarter turn, width 2 along x.
    assert sorted((round(x, 9), round(y, 9)) for x, y in corners) == [(0.0, 0.0), (0.0, 4.0), (2.0, 0.0), (2.0, 4.0)]


@pytest.mark.parametrize(
    ("b", "expected"),
    [
        ((3.9, 0.0, 0.0), True),  # 4 m boxes, centres 3.9 m apart along x: 0.1 m overlap
        ((4.1, 0.0, 0.0), False),
        ((4.0, 0.0, 0.0), True),  # touching edges are a contact
        ((0.0, 2.1, 0.0), False),  # widths 2 m: 0.1 m gap sideways
        ((0.0, 0.0, 1.0), True),  # same centre, any rotation
    ],
)
def test_axis_aligned_and_rotated_overlap(b, expected):
    a = box_corners(0.0, 0.0, 0.0, 4.0, 2.0)
    assert boxes_overlap(a, box_corners(b[0], b[1], b[2], 4.0, 2.0)) is expected


def test_separating_axis_of_the_turned_box_is_needed():
    # A unit square turned 45 deg reaches sqrt(2)/2 = 0.707 from its centre.  Centred at (1.2, 1.2)
    # its x-range [0.493, 1.907] overlaps the axis-aligned unit square's [-0.5, 0.5] (so do the
    # y-ranges), yet along the diagonal (1, 1)/sqrt(2) the square ends at 0.707 and the diamond
    # starts at 1.2 * sqrt(2) - 0.5 = 1.197: only the turned box's own axes separate them.
    square = box_corners(0.0, 0.0, 0.0, 1.0, 1.0)
    diamond = box_corners(1.2, 1.2, math.pi / 4, 1.0, 1.0)
    assert not boxes_overlap(square, diamond)
    assert boxes_overlap(square, box_corners(0.9, 0.0, math.pi / 4, 1.0, 1.0))  # 0.9 - 0.707 < 0.5


@pytest.mark.parametrize(
    ("p1", "p2", "q1", "q2", "expected"),
    [
        ((0, 0), (2, 2), (0, 2), (2, 0), True),  # X
        ((0, 0), (1, 0), (0, 1), (1, 1), False),  # parallel
        ((0, 0), (2, 0), (1, 0), (3, 0), True),  # collinear overlap
        ((0, 0), (1, 0), (2, 0), (3, 0), False),  # collinear apart
        ((0, 0), (1, 0), (1, 0), (1, 5), True),  # shared end point
        ((0, 0), (2, 0), (1, 0), (1, 3), True),  # T
        ((0, 0), (2, 0), (1, 0.01), (1, 3), False),  # T short of the stem
    ],
)
def test_segments_intersect(p1, p2, q1, q2, expected):
    assert segments_intersect(p1, p2, q1, q2) is expected
    assert segments_intersect(q1, q2, p1, p2) is expected


def test_point_in_axis_aligned_box_is_strict():
    assert point_in_box_axis_aligned(0.9, -0.9, 0.0, 0.0, 1.0, 1.0)
    assert not point_in_box_axis_aligned(1.0, 0.0, 0.0, 0.0, 1.0, 1.0)


def test_angle_mod_360():
    assert angle_deg_mod360(0.0, math.pi) == pytest.approx(180.0)
    assert angle_deg_mod360(0.0, 0.5 * math.pi) == pytest.approx(270.0)


def test_route_projection_stays_in_its_window():
    # A hairpin: out along y = 0 to x = 20, back along y = 4.  A point at (5, 3.9) is nearest the
    # return leg (s = 20 + 4 + 15 = 39) but inside the window [0, 10] it projects onto the out leg.
    path = RoutePath([0.0, 20.0, 20.0, 0.0], [0.0, 0.0, 4.0, 4.0])
    assert path.length == pytest.approx(44.0)
    s, d = path.project(5.0, 3.9, 0.0, 10.0)
    assert (s, d) == pytest.approx((5.0, 3.9))
    s, d = path.project(5.0, 3.9, 0.0, 44.0)
    assert (s, d) == pytest.approx((39.0, 0.1))
    # Behind the window's start the projection is clamped to it.
    s, d = path.project(1.0, 0.0, 3.0, 8.0)
    assert (s, d) == pytest.approx((3.0, 2.0))
    assert path.point_at(22.0) == pytest.approx((20.0, 2.0, math.pi / 2))
