"""The localization EKF and its message policy: consistency, dropouts, outliers, bad and late input."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
from scipy.stats import chi2

from paas.maps.geodesy import GeoReference, to_geodetic
from schemas.navigation import GnssFix, ImuSample, SpeedSample
from services.localization.core import Localizer
from services.localization.ekf import IKS, ITH, IV, IX, IY, KinematicEKF, Noise
from services.simulator.sensors.navigation import GnssSpec, NavigationSpec, compass_of_yaw
from tests.unit.localization.drives import run_filter, truth_and_messages

STATES = [0, 1, 2, 3, 5]  # x, y, yaw, v, gyro bias


@pytest.mark.parametrize("curved", [False, True])
def test_average_nees_within_chi_square_bounds_over_50_runs(curved):
    n = 50
    nees = []
    for seed in range(n):
        rows, _ = run_filter(truth_and_messages(seed, 6.0, curved=curved))
        nees.append([e @ np.linalg.solve(P[np.ix_(STATES, STATES)], e) for _, e, P, _ in rows])
    mean = np.asarray(nees)[:, 20:].mean(axis=0)  # after the first second
    lo, hi = chi2.ppf([0.025, 0.975], n * len(STATES)) / n
    inside = np.mean((mean > lo) & (mean < hi))
    assert lo < mean.mean() < hi, (lo, mean.mean(), hi)
    assert inside > 0.7, inside


def test_accuracy_and_convergence_on_a_curved_drive():
    rows, loc = run_filter(truth_and_messages(7, 20.0, curved=True))
    conv = [r for r in rows if r[3].converged]
    assert rows[0][3].converged is False and conv, "starts unconverged, converges"
    assert conv[0][0] < 2.0
    err = np.array([r[1] for r in conv])
    assert math.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2)) < 0.4
    assert math.degrees(math.sqrt(np.mean(err[:, 2] ** 2))) < 1.0
    assert math.sqrt(np.mean(err[:, 3] ** 2)) < 0.1
    assert abs(loc.state()[IKS] - 0.01) < 0.01, "the speedometer's 1 % scale error is learnt"
    assert loc.rejected.get("gnss.gated", 0) <= 2


def test_five_second_gnss_dropout_keeps_the_error_below_a_metre():
    spec = NavigationSpec().with_gnss(dropouts=((10.0, 15.0),))
    for seed in range(3):
        rows, _ = run_filter(truth_and_messages(seed, 16.0, curved=True, spec=spec))
        during = [r for r in rows if 10.0 <= r[0] <= 15.0]
        assert max(math.hypot(*r[1][:2]) for r in during) < 1.0
        assert all(r[3].converged for r in during), "a dropout does not un-converge (hysteresis)"
        sigma = [math.sqrt(r[2][IX, IX] + r[2][IY, IY]) for r in during]
        assert sigma[-1] > sigma[0], "the covariance grows without fixes"


def test_gnss_outliers_are_gated_and_counted():
    geo = GeoReference()

    def spoil(msgs):
        out = []
        for m in msgs:
            if isinstance(m, GnssFix) and 8.0 <= m.stamp < 9.0:  # 25 m jumps for a second
                lat, lon, alt = to_geodetic(geo, *_shift(m, geo, 25.0))
                m = msgspec.structs.replace(m, latitude=lat, longitude=lon, altitude=alt)
            out.append(m)
        return out

    rows, loc = run_filter(truth_and_messages(3, 12.0, curved=False), transform=spoil)
    assert loc.rejected["gnss.gated"] >= 9
    assert max(math.hypot(*r[1][:2]) for r in rows if r[0] > 3.0) < 1.0


def _shift(m: GnssFix, geo, d: float):
    from paas.maps.geodesy import to_map

    x, y, z = to_map(geo, m.latitude, m.longitude, m.altitude)
    return x + d, y, z


def test_nan_impossible_stale_duplicate_and_future_messages_are_rejected_and_counted():
    frames = truth_and_messages(1, 3.0, curved=False)
    _, loc = run_filter(frames)
    before = loc.state().copy()
    t = frames[-1][0]
    bad = [
        GnssFix(session="s", stamp=t + 0.01, latitude=math.nan, longitude=0.0),
        GnssFix(session="s", stamp=t + 0.01, latitude=95.0, longitude=0.0),
        GnssFix(session="s", stamp=t + 0.01, latitude=10.0, longitude=10.0),  # 1000 km from the map
        ImuSample(session="s", stamp=t + 0.01, accel_x=1e3, accel_y=0, accel_z=9.8, gyro_z=0.0, compass=0.0),
        ImuSample(session="s", stamp=math.inf, accel_x=0, accel_y=0, accel_z=9.8, gyro_z=0.0, compass=0.0),
        SpeedSample(session="s", stamp=t + 0.01, speed=-3.0),
        SpeedSample(session="s", stamp=t - 2.0, speed=5.0),  # older than the history window
        frames[-1][5][-1],  # the last IMU sample again
        SpeedSample(session="s", stamp=t + 50.0, speed=5.0),  # clock jump
    ]
    for m in bad:
        assert loc.push(m) is None
    assert loc.rejected["gnss.invalid"] == 3
    assert loc.rejected["imu.invalid"] == 2 and loc.rejected["speed.invalid"] == 1
    assert loc.rejected["speed.stale"] == 1 and loc.rejected["imu.duplicate"] == 1
    assert loc.rejected["speed.future"] == 1
    np.testing.assert_array_equal(loc.state(), before)


def test_late_messages_inside_the_window_give_the_in_order_result():
    frames = truth_and_messages(2, 6.0, curved=True)
    _, in_order = run_filter(frames)
    held: list = []

    def delay(msgs):
        """GNSS fixes arrive 0.2 s (4 ticks) late, after newer IMU samples."""
        out = [m for m in msgs if not isinstance(m, GnssFix)]
        due = [m for m in held if m.stamp <= msgs[-1].stamp - 0.2 + 1e-9]
        for m in due:
            held.remove(m)
        held.extend(m for m in msgs if isinstance(m, GnssFix))
        return out + due

    _, late = run_filter(frames, transform=delay)
    assert late.accepted["late"] > 20
    # identical up to the fixes still held back at the end
    s_late, s_ok = late.state(), in_order.state()
    assert abs(s_late[IX] - s_ok[IX]) < 0.2 and abs(s_late[IY] - s_ok[IY]) < 0.2
    assert abs(s_late[ITH] - s_ok[ITH]) < 0.01


def test_exact_replay_of_a_swapped_pair():
    frames = truth_and_messages(4, 2.0, curved=True)
    msgs = [m for f in frames for m in f[5]]
    a = Localizer(GeoReference())
    for m in msgs:
        a.push(m)
    swapped = list(msgs)
    i = len(swapped) - 8
    swapped[i], swapped[i + 3] = swapped[i + 3], swapped[i]
    b = Localizer(GeoReference())
    for m in swapped:
        b.push(m)
    np.testing.assert_allclose(a.state(), b.state(), atol=1e-9)
    np.testing.assert_allclose(a.kf.P, b.kf.P, atol=1e-12)


def test_prediction_equations_straight_and_compass_convention():
    kf = KinematicEKF(Noise())
    kf.x = np.array([[0.0, 0.0, 0.5, 10.0, 1.0, 0.0, 0.0]]).T
    kf.P = np.eye(7) * 0.01
    kf.omega_m = 0.0
    kf.predict_dt(0.1)
    d = 10.0 * 0.1 + 0.5 * 1.0 * 0.01
    assert kf.x[IX, 0] == pytest.approx(d * math.cos(0.5)) and kf.x[IY, 0] == pytest.approx(d * math.sin(0.5))
    assert kf.x[IV, 0] == pytest.approx(10.1)
    # CARLA compass: north (+y) = 0, east (+x) = pi/2, clockwise
    assert compass_of_yaw(math.pi / 2) == pytest.approx(0.0) and compass_of_yaw(0.0) == pytest.approx(math.pi / 2)
    y, *_ = kf.innovation("compass", np.array([compass_of_yaw(0.5)]))
    assert y[0] == pytest.approx(0.0, abs=1e-12)


def test_sensor_rates_and_dropout_windows():
    spec = NavigationSpec(gnss=GnssSpec(dropouts=((1.0, 2.0),)))
    frames = truth_and_messages(0, 3.0, curved=False, spec=spec)
    kinds = [[type(m).__name__ for m in f[5]] for f in frames]
    assert sum("GnssFix" in k for k in kinds) == 31 - 10
    assert all(k[-1] == "ImuSample" for k in kinds) and sum("SpeedSample" in k for k in kinds) == 61
    assert not any("GnssFix" in k for f, k in zip(frames, kinds, strict=True) if 1.0 <= f[0] < 2.0)
