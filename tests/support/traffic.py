"""Stepping a bare simulator ``Traffic`` in unit tests: the ego far away, no pedestrians, lights of seed 0."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from services.simulator.world.lights import LightController
from services.simulator.world.traffic import DriverRanges, EgoView

FAR_EGO = EgoView(x=1e6, y=1e6, yaw=0.0, v=0.0)
NO_PEDESTRIANS = np.zeros(0)
# Every driver the same (degenerate ranges: no per-driver variation).
IDENTICAL_DRIVERS = DriverRanges(
    speed_factor=(1.0, 1.0),
    time_gap=(1.4, 1.4),
    min_gap=(2.0, 2.0),
    accel=(2.0, 2.0),
    comfortable_decel=(3.0, 3.0),
    wander=(0.0, 0.0),
    wander_period=(6.0, 6.0),
)


def drive_traffic(tr, net, seconds: float, each: Callable[[float], object] | None = None, *, dt: float = 0.05) -> float:
    """Step ``tr`` for ``seconds`` (s) at ``dt`` (s), calling ``each(t)`` after every step; returns the end time (s)."""
    lights = LightController(net, np.random.default_rng(0))
    t = 0.0
    for _ in range(round(seconds / dt)):
        tr.step(t, dt, FAR_EGO, lights, NO_PEDESTRIANS, NO_PEDESTRIANS)
        t = round(t + dt, 9)
        if each is not None:
            each(t)
    return t
