"""A `crosswalk` stop holds the ego only while it can still stop comfortably, like a yellow light.

The pipeline sends one 0.5 m before a crosswalk a pedestrian is on or due at; a far one must stop the
ego before it, one too close to stop for comfortably must be dropped (never an emergency stop on the
crosswalk), and a red light at the same place must hold either way.
"""

from __future__ import annotations

import pytest

from services.planner.core.planner import Planner
from services.planner.scenarios import straight_request


@pytest.mark.parametrize("kind", ["crosswalk", "yellow_light"])
def test_far_crosswalk_stop_is_held(kind):
    reply = Planner().plan(straight_request(v=10.0, stops=[(37.25, 0.0, kind)]))
    assert reply.status == "ok"
    assert reply.stats.active_stop is not None
    # the front bumper (ego centre + 2.25 m) stays behind the stop point over the whole plan
    assert max(reply.trajectory.x) + 2.25 <= 37.25 + 1e-6


def test_near_crosswalk_stop_is_dropped_but_a_red_light_is_not():
    # 10 m/s with the point 8 m ahead of the bumper needs 6.25 m/s^2 > the comfortable deceleration
    near = Planner().plan(straight_request(v=10.0, stops=[(15.25, 0.0, "crosswalk")]))
    assert near.stats.active_stop is None and near.mode != "stopping"
    assert max(near.trajectory.x) > 40.0, "it drives on over the crosswalk"
    red = Planner().plan(straight_request(v=10.0, stops=[(15.25, 0.0, "red_light")]))
    assert red.stats.active_stop is not None
