"""Layout collisions: the ego hitting the roadside buildings and poles counts once, penalty 0.65."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.simulator.scoring import ScoreKeeper
from services.simulator.scoring.geometry import box_corners, box_overlaps_many, boxes_overlap
from services.simulator.world.buildings import BUILDING, POLE, StaticBoxes, statics_for


def _boxes(rows) -> StaticBoxes:
    a = np.array(rows, dtype=float)
    return StaticBoxes(*(a[:, k] for k in range(6)), kind=a[:, 6].astype(np.int8))


def test_vectorised_overlap_matches_the_scalar_separating_axis_test():
    rng = np.random.default_rng(4)
    ego = box_corners(0.0, 0.0, 0.3, 4.5, 1.8)
    n = 2000
    x, y = rng.uniform(-8, 8, n), rng.uniform(-8, 8, n)
    yaw, length, width = rng.uniform(-3.2, 3.2, n), rng.uniform(0.2, 12, n), rng.uniform(0.2, 8, n)
    fast = box_overlaps_many(ego, x, y, yaw, length, width)
    slow = [boxes_overlap(ego, box_corners(x[i], y[i], yaw[i], length[i], width[i])) for i in range(n)]
    assert fast.tolist() == slow
    assert 0.1 < fast.mean() < 0.9  # both outcomes exercised


def test_driving_into_a_building_is_one_layout_collision(straight_map, straight_route, frame):
    # A 10 x 8 m building whose near face is at y = -6.0, beside x = 60 (the lane's right edge is y = -3.5).
    statics = _boxes([(60.0, -10.0, 0.0, 10.0, 8.0, 6.0, BUILDING)])
    sk = ScoreKeeper(straight_route(200.0), straight_map(), scenario="s", seed=0, session="s", statics=statics)
    k, x, y = 0, 0.0, -1.75
    contact = []
    while x < 58.0:  # along the lane, then a swerve to the right and 60 ticks pressed against the wall
        sk.update(frame(k, x, y))
        k, x = k + 1, x + 0.5
    for _ in range(80):
        y = max(y - 0.25, -6.4)
        sk.update(frame(k, x, y, yaw=-0.5 if y > -6.4 else -math.pi / 2, v=2.0 if y > -6.4 else 0.0))
        contact.append(y)
        k += 1
    m = sk.metrics()
    layout = [e for e in m.infractions if e.kind == "collision_layout"]
    assert len(layout) == 1
    (event,) = layout
    assert event.actor == "building-0" and event.penalty == pytest.approx(0.65)
    assert "type=static.building" in event.detail
    others = [e.penalty for e in m.infractions if e.kind != "collision_layout"]
    assert m.infraction_penalty == pytest.approx(0.65 * math.prod(others))


def test_a_clean_drive_beside_poles_counts_nothing_and_a_pole_hit_counts(straight_map, straight_route, frame):
    # Poles 0.6 m outside the lane edge (y = -3.5) every 20 m: the ego at the lane centre passes them all.
    poles = [(x, -4.225, 0.0, 0.25, 0.25, 4.0, POLE) for x in range(10, 200, 20)]
    statics = _boxes(poles)
    clean = ScoreKeeper(straight_route(200.0), straight_map(), scenario="s", seed=0, session="s", statics=statics)
    hit = ScoreKeeper(straight_route(200.0), straight_map(), scenario="s", seed=0, session="s", statics=statics)
    for k in range(0, 200):
        clean.update(frame(k, 0.5 * k))
        # The second ego drifts 1.5 m right (its right side at y = -4.15, into the row of poles) past x = 45.
        hit.update(frame(k, 0.5 * k, -1.75 - (1.5 if 0.5 * k > 45.0 else 0.0)))
    assert clean.metrics().infractions == []
    kinds = [(e.kind, e.actor) for e in hit.metrics().infractions if e.kind == "collision_layout"]
    # Poles at x = 50, 70, 90 are hit (each more than 3 m from the last counted place): three events.
    assert kinds == [("collision_layout", f"pole-{i}") for i in (2, 3, 4)]


def test_scenario_routes_are_clear_of_the_generated_statics(town):
    # The generated boxes stand off every lane: an ego on a planned route's centreline never touches one.
    from paas.maps import plan_route

    rm = town("Town01")
    st = statics_for(rm)
    assert st.n > 100
    # The unprotected left turn scenario's route (the generator once left a pole in its exit lane).
    r = plan_route(rm, (392.60, -0.63, 2.4264), (334.88, -25.79))
    h = np.unwrap(np.arctan2(np.gradient(r.y), np.gradient(r.x)))
    for x, y, yaw in zip(r.x[::2], r.y[::2], h[::2], strict=True):
        k = st.within(x, y, 3.0)
        if len(k):
            assert not box_overlaps_many(
                box_corners(x, y, yaw, 4.5, 1.8), *(a[k] for a in (st.x, st.y, st.yaw, st.length, st.width))
            ).any()
