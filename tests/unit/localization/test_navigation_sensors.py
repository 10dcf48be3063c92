"""The simulator's navigation sensor models (noise statistics, frames, rates) and the scenario section."""

from __future__ import annotations

import math

import numpy as np
import pytest

from paas.maps.geodesy import GeoReference, to_map
from schemas.navigation import GnssFix, ImuSample, SpeedSample
from services.simulator.sensors.navigation import GRAVITY, GnssSpec, NavigationSensors, NavigationSpec
from services.simulator.world.scenario import ScenarioError, parse_scenario

BASE = """name: nav_test
description: x
town: Town01
start: {x: 0, y: 0, yaw: 0}
goal: {x: 10, y: 0}
"""


def _collect(spec: NavigationSpec, n: int, motion):
    sensors = NavigationSensors(spec, GeoReference(), seed=3)
    out = {GnssFix: [], ImuSample: [], SpeedSample: []}
    for k in range(n):
        t = 0.05 * k
        x, y, yaw, v = motion(t)
        for m in sensors.sample(k, t, x, y, yaw, v):
            out[type(m)].append((m, (x, y, yaw, v)))
    return out, sensors


def test_noise_statistics_standing_still():
    spec = NavigationSpec(gnss=GnssSpec(bias_m=(2.0, -1.0)))
    out, _ = _collect(spec, 4000, lambda t: (50.0, 20.0, 0.3, 0.0))
    xy = np.array([to_map(GeoReference(), m.latitude, m.longitude)[:2] for m, _ in out[GnssFix]])
    assert len(xy) == 2000, "10 Hz"
    assert xy.mean(axis=0) == pytest.approx([52.0, 19.0], abs=0.08), "the constant bias"
    assert xy.std(axis=0) == pytest.approx([1.0, 1.0], abs=0.05), "σ 1 m per axis"
    imu = [m for m, _ in out[ImuSample]]
    assert len(imu) == 4000, "20 Hz"
    az = np.array([m.accel_z for m in imu])
    ax = np.array([m.accel_x for m in imu])
    assert az.mean() == pytest.approx(GRAVITY, abs=0.01) and ax.std() == pytest.approx(0.1, abs=0.01)
    compass = np.array([m.compass for m in imu])
    err = np.remainder(compass - (0.5 * math.pi - 0.3) + math.pi, 2 * math.pi) - math.pi
    assert np.degrees(err.std()) == pytest.approx(2.0, abs=0.15) and abs(np.degrees(err.mean())) < 0.1
    speeds = np.array([m.speed for m, _ in out[SpeedSample]])
    assert speeds.min() >= 0.0, "a speedometer never reads negative"


def test_turning_drive_gyro_accelerometer_and_speedometer_scale():
    omega, v = 0.2, 8.0
    r = NavigationSpec().rear_to_centre
    out, sensors = _collect(NavigationSpec(), 1200, lambda t: (0.0, 0.0, math.remainder(omega * t, 2 * math.pi), v))
    imu = [m for m, _ in out[ImuSample]][1:]
    gz = np.array([m.gyro_z for m in imu])
    assert gz.mean() == pytest.approx(omega + sensors.gyro_bias, abs=0.003)
    ay = np.array([m.accel_y for m in imu])
    ax = np.array([m.accel_x for m in imu])
    assert ay.mean() == pytest.approx(v * omega, abs=0.01), "centripetal v ω to the left"
    assert ax.mean() == pytest.approx(-r * omega * omega, abs=0.01), "at the centre, ahead of the rear axle"
    sp = np.array([m.speed for m, _ in out[SpeedSample]])
    assert sp.mean() == pytest.approx(v * 1.01, abs=0.01), "1 % scale error"


def test_scenario_navigation_section():
    sc = parse_scenario(
        BASE
        + "navigation:\n  gnss: {sigma: 0.5, bias: [1, -2], dropouts: [[10, 15], [20, 21]]}\n"
        + "  imu: {gyro_sigma: 0.02}\n  speedometer: {scale_error: 0}\n"
    )
    nav = sc.navigation
    assert nav.gnss.sigma_m == 0.5 and nav.gnss.bias_m == (1.0, -2.0)
    assert nav.gnss.dropouts == ((10.0, 15.0), (20.0, 21.0))
    assert nav.imu.gyro_sigma == 0.02 and nav.speedometer.scale_error == 0.0
    assert parse_scenario(BASE).navigation == NavigationSpec()
    for bad, where in (
        ("  gnss: {dropouts: [[15, 10]]}\n", "dropouts[0]"),
        ("  gnss: {bogus: 1}\n", "gnss.bogus"),
        ("  gnss: {bias: [1]}\n", "gnss.bias"),
        ("  imu: {accel_sigma: -1}\n", "imu.accel_sigma"),
    ):
        with pytest.raises(ScenarioError, match=where.replace("[", r"\[").replace("]", r"\]")):
            parse_scenario(BASE + "navigation:\n" + bad)


def test_a_rate_that_does_not_divide_the_tick_rate_is_refused():
    with pytest.raises(ValueError, match="not the tick rate"):
        NavigationSensors(NavigationSpec(gnss=GnssSpec(rate_hz=3.0)), GeoReference())
