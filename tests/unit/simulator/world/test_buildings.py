"""The generated roadside buildings and poles stand off every lane (what the ego may hit is off the road)."""

from __future__ import annotations

import numpy as np

from services.simulator.world.buildings import BUILDING, BUILDING_MARGIN, POLE_MARGIN, generate


def test_no_box_reaches_into_any_lane_of_town01(town):
    rm = town("Town01")
    st = generate(rm)
    assert st.n > 300
    types = sorted({lane.type for lane in rm.lanes.values()})
    u = np.array([-0.5, 0.5, 0.5, -0.5, 0.0])
    v = np.array([-0.5, -0.5, 0.5, 0.5, 0.0])
    bad = []
    for i in range(st.n):
        c, s = np.cos(st.yaw[i]), np.sin(st.yaw[i])
        px = st.x[i] + c * u * st.length[i] - s * v * st.width[i]
        py = st.y[i] + s * u * st.length[i] + c * v * st.width[i]
        margin = BUILDING_MARGIN if st.kind[i] == BUILDING else POLE_MARGIN
        for x, y in zip(px, py, strict=True):
            for ty in types:  # the nearest lane of each type: a narrow neighbour must not hide a wide lane
                m = rm.nearest_lane(float(x), float(y), types=frozenset({ty}))
                if m is not None and abs(m.lateral) < 0.5 * float(rm.lanes[m.key].width[m.index]) + margin - 0.05:
                    bad.append((i, ty))
    assert not bad, bad[:5]
