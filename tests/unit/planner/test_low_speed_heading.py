"""Low-speed lateral planning (Werling's d(s)) reads the heading error modulo 2 pi.

A yaw of 0.02 rad and of 0.02 + 2 pi rad is the same pose; stitched starts carry unwrapped yaws (the
previous plan's yaw is interpolated after np.unwrap), so near a heading of +-pi the start yaw often
differs from the path's by about 2 pi. The initial slope d'(0) = (1 - kappa d) tan(dtheta) must come out
the same: before the fix every candidate of a stopped ego beside its lane was rejected (seen blocking
the ego for good on long_route_mixed)."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from services.planner.core.planner import Planner
from services.planner.scenarios import straight_request


@pytest.mark.parametrize("turns", [1, -1, 2])
def test_a_full_turn_in_the_start_yaw_changes_nothing(turns):
    base = straight_request(v=0.0, desired_speed=8.0, request_id="low")
    base = msgspec.structs.replace(base, ego=msgspec.structs.replace(base.ego, y=2.5, yaw=0.02))
    wrapped = msgspec.structs.replace(base, ego=msgspec.structs.replace(base.ego, yaw=0.02 + turns * 2 * math.pi))
    planner = Planner()
    a, b = planner.plan(base), planner.plan(wrapped)
    assert a.status == "ok" and b.status == "ok", (b.status, b.stats.rejected)
    assert a.mode == b.mode
    np.testing.assert_allclose(a.trajectory.x, b.trajectory.x, atol=1e-6)
    np.testing.assert_allclose(a.trajectory.y, b.trajectory.y, atol=1e-6)
    assert a.stats.feasible == b.stats.feasible > 0
