"""The IDM speed model of prediction (services.prediction.longitudinal), checked against its equations."""

from __future__ import annotations

import numpy as np
import pytest

from services.prediction import longitudinal as lon

P = lon.IdmParams()
INF = np.inf


def straight(h: int = 1, m: int = 200) -> tuple[np.ndarray, np.ndarray]:
    S = np.tile(np.arange(m, dtype=float), (h, 1))
    return S, np.full((h, m), INF)


def profile(v0, vt=None, lead_gap=INF, lead_v=0.0, stop_gap=INF, n=50, dt=0.1, **kw):
    S, vt_ = straight()
    if vt is not None:
        vt_ = np.full_like(S, vt) if np.isscalar(vt) else vt
    return lon.idm_profiles(
        S, vt_, np.array([v0]), np.array([lead_gap]), np.array([lead_v]), np.array([stop_gap]), n, dt, P, **kw
    )


def test_free_road_acceleration_is_idm_free_law():
    v, _ = profile(5.0, vt=10.0, n=1, dt=0.01)
    expected = P.a_max * (1.0 - (5.0 / 10.0) ** 4)
    assert (v[0, 1] - 5.0) / 0.01 == pytest.approx(expected, rel=1e-6)


def test_settles_at_desired_speed_and_never_exceeds_it():
    v, s = profile(3.0, vt=8.0, n=300)
    assert v.max() <= 8.0 + 1e-9
    assert v[0, -1] == pytest.approx(8.0, abs=0.05)
    assert np.all(np.diff(s[0]) >= 0)


def test_stops_behind_standing_leader_keeping_at_least_the_minimum_gap():
    v, s = profile(10.0, vt=10.0, lead_gap=40.0, lead_v=0.0, n=200)
    assert v[0, -1] < 0.05
    assert 40.0 - s[0, -1] >= P.s0 * 0.5
    assert s[0, -1] > 25.0  # it does close most of the gap


def test_follows_a_moving_leader_at_its_speed():
    v, s = profile(10.0, vt=15.0, lead_gap=30.0, lead_v=8.0, n=400)
    assert v[0, -1] == pytest.approx(8.0, abs=0.2)
    gap = 30.0 + 8.0 * 40.0 - s[0, -1]
    assert gap > P.s0 + 8.0 * P.T * 0.8


def test_stops_before_a_stop_line():
    v, s = profile(8.0, vt=10.0, stop_gap=30.0, n=200)
    assert v[0, -1] < 0.05
    assert s[0, -1] <= 30.0


def test_anticipates_a_curve_with_comfortable_braking():
    S, vt = straight()
    vt[:] = 12.0
    vt[:, 60:] = 5.0  # a bend from 60 m on
    v, s = lon.idm_profiles(S, vt, np.array([12.0]), np.array([INF]), np.array([0.0]), np.array([INF]), 80, 0.1, P)
    # IDM's free term lags the braking curve (it reaches -b only at v = 1.26 v0), as the simulator's
    # drivers do: braking starts well before the bend and the bend speed is reached within it.
    assert np.interp(52.0, s[0], v[0]) < 11.5
    assert np.interp(60.0, s[0], v[0]) < 9.0
    assert np.interp(80.0, s[0], v[0]) <= 5.5
    assert np.min(np.diff(v[0]) / 0.1) >= -P.b - 1e-6  # never harder than comfortable braking


def test_residual_keeps_observed_braking_for_a_while():
    plain, _ = profile(10.0, vt=10.0, n=30)
    braking, _ = profile(10.0, vt=10.0, n=30, a0=np.array([-2.0]))
    assert plain[0, 10] == pytest.approx(10.0, abs=1e-6)
    # -2 m/s^2 decaying over 1 s loses 1.26 m/s by 1 s, less what IDM's free term wins back below v0
    assert braking[0, 10] < 10.0 - 0.5
    assert braking[0, 10] > 10.0 - 2.0


def test_leader_moving_off_lets_the_queue_start():
    stay, _ = profile(0.0, vt=8.0, lead_gap=3.0, lead_v=0.0, n=50)
    go, _ = profile(0.0, vt=8.0, lead_gap=3.0, lead_v=0.0, n=50, lead_a=np.array([1.5]))
    assert stay[0, -1] < 0.1
    assert go[0, -1] > 2.0


def test_braking_leader_stops_and_the_follower_stops_behind_it():
    # Leader 20 m ahead at 8 m/s braking at 2 m/s^2: it stops after 16 m, 36 m ahead of the start.
    v, s = profile(8.0, vt=10.0, lead_gap=20.0, lead_v=8.0, n=80, lead_a=np.array([-2.0]))
    steady, _ = profile(8.0, vt=10.0, lead_gap=20.0, lead_v=8.0, n=80)
    assert v[0, -1] < 0.2 and steady[0, -1] > 7.0  # a constant-speed leader would let it cruise on
    assert 36.0 - s[0, -1] >= P.s0 - 0.3  # keeps (about) the minimum gap to where the leader stood still


def test_accelerating_leader_is_followed_faster_but_not_beyond_the_desired_speed():
    fast, _ = profile(5.0, vt=12.0, lead_gap=8.0, lead_v=5.0, n=50, lead_a=np.array([1.5]))
    steady, _ = profile(5.0, vt=12.0, lead_gap=8.0, lead_v=5.0, n=50)
    assert fast[0, -1] > steady[0, -1] + 2.0 and fast.max() <= 12.0 + 1e-9


def test_cruise_speed_inverts_the_free_law():
    limit = np.array([20.0])
    v0 = 10.0
    a = P.a_max_inverse * (1.0 - (v0 / 14.0) ** 4)
    assert lon.cruise_speeds(np.array([v0]), np.array([a]), limit, P)[0] == pytest.approx(14.0, rel=1e-6)
    assert lon.cruise_speeds(np.array([10.0]), np.array([0.0]), limit, P)[0] == pytest.approx(10.0)
    assert lon.cruise_speeds(np.array([10.0]), np.array([-1.0]), limit, P)[0] == pytest.approx(10.0)
    # capped at the lane limit, and a crawling vehicle wants a share of the limit
    assert lon.cruise_speeds(np.array([19.0]), np.array([2.0]), limit, P)[0] == pytest.approx(20.0)
    assert lon.cruise_speeds(np.array([2.0]), np.array([0.0]), limit, P)[0] == pytest.approx(P.speed_factor * 20.0)


def test_curve_speeds_hold_lateral_acceleration():
    k = np.array([0.0, 0.1, -0.2])
    v = lon.curve_speeds(k, 3.0)
    assert np.isinf(v[0])
    assert v[1] ** 2 * 0.1 == pytest.approx(3.0)
    assert v[2] ** 2 * 0.2 == pytest.approx(3.0)


def test_first_hit_skips_column_zero():
    hit = np.array([[True, False, True], [False, False, False], [False, True, True]])
    assert lon.first_hit(hit).tolist() == [2, -1, 1]


def test_lane_curvatures_of_a_circle_and_a_line():
    r = 10.0
    s = np.arange(0.0, 15.0)
    heading = np.concatenate([s / r, np.zeros(15)])
    lane = np.repeat([0, 1], 15)
    kappa = lon.lane_curvatures(heading, np.concatenate([s, s]), lane, 2)
    assert kappa[0] == pytest.approx(1.0 / r, rel=0.05)
    assert kappa[1] == pytest.approx(0.0, abs=1e-9)


def test_predictor_lets_the_follower_brake_with_a_braking_leader(tmp_path, frame):
    from paas.maps import RoadMap, parse_xodr
    from schemas.session import Actor
    from services.prediction.graph import build_dense_graph
    from services.prediction.predictor import Predictor
    from tests.unit.prediction.test_prediction_graph_lc import XODR

    path = tmp_path / "lc.xodr"
    path.write_text(XODR)
    road_map = RoadMap(parse_xodr(path))
    g = build_dense_graph(road_map, map_text=XODR, use_cache=False)
    gt = frame(
        Actor(id="lead", kind="vehicle", x=30.0, y=-5.25, yaw=0.0, v=8.0, a=-3.0),
        Actor(id="follow", kind="vehicle", x=15.0, y=-5.25, yaw=0.0, v=8.0),
    )
    with_accel = Predictor(road_map, graph=g).predict(gt)["follow"]
    without = Predictor(road_map, graph=g, idm=lon.IdmParams(leader_accel=False)).predict(gt)["follow"]
    end_with = max(h.x[-1] for h in with_accel)
    end_without = max(h.x[-1] for h in without)
    # The leader stops about 10.7 m on (at x ~ 40.7): the follower stays behind it; at constant speed it would not.
    assert end_with < 40.7 - 4.5 + 0.5 < end_without
