"""Synthetic drives for the localization tests: a kinematic bicycle, the simulator's sensor models."""

from __future__ import annotations

import math

import numpy as np

from paas.maps.geodesy import GeoReference
from services.localization.core import FilterConfig, Localizer
from services.simulator.sensors.navigation import NavigationSensors, NavigationSpec
from services.simulator.world.vehicle import Bicycle, VehicleParams

DT = 0.05


def truth_and_messages(seed: int, T: float, *, curved: bool, spec: NavigationSpec | None = None, v0: float = 5.0):
    """[(t, x, y, yaw, v, messages)] of one drive and the sensors (their true gyro bias)."""
    b = Bicycle.from_centre(VehicleParams(), 10.0, 20.0, 0.3, v0)
    sensors = NavigationSensors(spec or NavigationSpec(), GeoReference(), seed=seed)
    frames = []
    for k in range(round(T / DT) + 1):
        t = k * DT
        x, y = b.centre
        st = b.state
        frames.append((t, x, y, st.yaw, st.v, sensors.sample(k, t, x, y, st.yaw, st.v), sensors.gyro_bias))
        steer = 0.08 * math.sin(0.4 * t) if curved else 0.0
        b.step(steer, 0.3 * math.sin(0.3 * t), DT)
    return frames


def run_filter(frames, config: FilterConfig | None = None, *, transform=None):
    """Feed every message (through `transform(list) -> list` when given); per IMU estimate: (t, err, loc)."""
    loc = Localizer(GeoReference(), config)
    rows = []
    for t, x, y, yaw, v, msgs, bias in frames:
        for m in transform(msgs) if transform else msgs:
            est = loc.push(m)
            if est is not None:
                s = loc.state()
                err = np.array([s[0] - x, s[1] - y, math.remainder(s[2] - yaw, 2 * math.pi), s[3] - v, s[5] - bias])
                rows.append((t, err, loc.kf.P.copy(), est))
    return rows, loc
