"""Lane-change hypotheses (issue #4): lateral neighbours, evidence, probability rule, joining path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from paas.maps import RoadMap, load_map, parse_xodr
from schemas.session import Actor
from services.prediction import lane_change as lc
from services.prediction.graph import build_dense_graph
from services.prediction.predictor import Predictor
from tests.unit.prediction.conftest import CARLA_DIR
from tests.unit.prediction.test_prediction_graph_lc import XODR

# Two 3.5 m lanes driven along +x: lane -1 centre at y = -1.75 (the driver's left), lane -2 at y = -5.25.
Y_LEFT, Y_RIGHT = -1.75, -5.25


@pytest.fixture(scope="module")
def two_lanes(tmp_path_factory):
    path = tmp_path_factory.mktemp("lc") / "lc.xodr"
    path.write_text(XODR)
    road_map = RoadMap(parse_xodr(path))
    graph = build_dense_graph(road_map, map_text=XODR, use_cache=False)
    return road_map, graph


def _actor(x, y, yaw, v=10.0, aid="v"):
    return Actor(id=aid, kind="vehicle", x=x, y=y, yaw=yaw, v=v)


def test_lateral_neighbours_of_a_two_lane_one_way_road(two_lanes):
    _, g = two_lanes
    li_left = np.flatnonzero(g.y > -3.5)  # nodes of lane -1
    li_right = np.flatnonzero(g.y < -3.5)
    assert np.all(g.left[li_left] == -1) and np.all(g.right[li_right] == -1)
    assert np.all(g.y[g.right[li_left]] == pytest.approx(Y_RIGHT))
    assert np.all(g.y[g.left[li_right]] == pytest.approx(Y_LEFT))
    # The neighbour is the node alongside (same x within half a node spacing).
    assert np.max(np.abs(g.x[g.right[li_left]] - g.x[li_left])) <= 0.5 * g.step + 1e-9
    lane_l, lane_r = int(g.lane[li_left[0]]), int(g.lane[li_right[0]])
    assert g.lane_right[lane_l] == lane_r and g.lane_left[lane_r] == lane_l
    assert g.lane_left[lane_l] == -1 and g.lane_right[lane_r] == -1


def test_no_neighbours_across_directions_or_in_junctions(graph01):
    # Town01: one lane per direction everywhere, so no same-direction neighbour at all.
    assert not (graph01.left >= 0).any() and not (graph01.right >= 0).any()
    path = CARLA_DIR / "Town10HD.xodr"
    if not path.is_file():
        pytest.skip("Town10HD.xodr absent")
    road_map = load_map(path)
    g = build_dense_graph(road_map, use_cache=False)
    junction = np.array([road_map.lanes[k].in_junction for k in g.lane_keys])
    for side in (g.left, g.right):
        has = np.flatnonzero(side >= 0)
        assert len(has) > 100
        assert not junction[g.lane[has]].any() and not junction[g.lane[side[has]]].any()
        # Same direction, one lane (about 3.5 m) apart.
        dh = np.angle(np.exp(1j * (g.heading[has] - g.heading[side[has]])))
        assert np.max(np.abs(dh)) < math.radians(15)
        gap = np.hypot(g.x[side[has]] - g.x[has], g.y[side[has]] - g.y[has])
        assert 2.5 < np.median(gap) < 4.5


def test_changing_vehicle_gets_a_hypothesis_that_joins_the_target_lane(two_lanes, frame):
    road_map, g = two_lanes
    p = Predictor(road_map, graph=g)
    rate = 0.8  # m/s towards the left lane, from the heading
    yaw = math.asin(rate / 10.0)
    out = p.predict(frame(_actor(10.0, Y_RIGHT + 0.4, yaw)), horizon=5.0, dt=0.1)["v"]
    info = p.last_lane_changes["v"]
    assert info["side"] == 1 and info["rate"] == pytest.approx(rate)
    want = lc.probability(p.lane_change, rate, 0.4)
    assert info["probability"] == pytest.approx(float(want))
    assert len(out) == 2 and sum(h.probability for h in out) == pytest.approx(1.0)
    change = out[info["hypotheses"][0]]
    keep = out[1 - info["hypotheses"][0]]
    assert change.probability == pytest.approx(float(want))
    y = np.asarray(change.y)
    assert y[0] == pytest.approx(Y_RIGHT + 0.4)
    assert abs(y[-1] - Y_LEFT) < 0.3  # on the left lane's centre after 5 s
    assert np.all(np.diff(y) > -0.02) and y.max() < Y_LEFT + 0.3  # smooth: no swerve back, no overshoot
    # Starts moving sideways at about the observed rate (the path joins at the vehicle's phase).
    assert np.mean(np.diff(y[:6])) / 0.1 == pytest.approx(rate, abs=0.35)
    assert abs(keep.y[-1] - Y_RIGHT) < 0.3


def test_no_lateral_evidence_predicts_as_without_the_model(two_lanes, frame):
    road_map, g = two_lanes
    with_model, without = Predictor(road_map, graph=g), Predictor(road_map, graph=g, lane_change=None)
    gt = frame(_actor(10.0, Y_RIGHT + 0.1, 0.0, aid="a"), _actor(40.0, Y_LEFT, -0.005, aid="b"))
    a, b = with_model.predict(gt), without.predict(gt)
    assert not with_model.last_lane_changes and "lane_change" not in with_model.stats
    assert a.keys() == b.keys()
    for aid in a:
        assert [(h.probability, h.x, h.y, h.yaw) for h in a[aid]] == [(h.probability, h.x, h.y, h.yaw) for h in b[aid]]


def test_slow_vehicles_and_lanes_without_neighbour_get_none(two_lanes, frame):
    road_map, g = two_lanes
    p = Predictor(road_map, graph=g)
    yaw = math.asin(0.9)  # a large rate, but 1 m/s is below min_speed
    p.predict(frame(_actor(10.0, Y_RIGHT, yaw, v=1.0, aid="slow"), _actor(30.0, Y_LEFT, 0.1, aid="edge")))
    # "edge" drives left out of the left lane: there is no lane there.
    assert not p.last_lane_changes


def test_probability_rule_and_smoothstep():
    m = lc.LaneChangeModel()
    rates = np.linspace(-1.0, 2.0, 31)
    p = lc.probability(m, rates, np.zeros_like(rates))
    assert np.all(np.diff(p) > 0) and p[0] < 0.01 and p[-1] > 0.99
    assert float(lc.probability(m, 0.0, 0.0)) == pytest.approx(1.0 / (1.0 + math.exp(-m.b0)))
    f = np.linspace(0.0, 1.0, 57)
    assert np.allclose(lc.smoothstep_inverse(lc.smoothstep(f)), f, atol=2e-3)
    assert lc.smoothstep(np.array([0.0, 0.5, 1.0])).tolist() == [0.0, 0.5, 1.0]


def test_shifted_path_starts_at_the_vehicle_and_ends_on_the_lane():
    x = np.arange(0.0, 60.0)[None, :]
    y = np.zeros_like(x)
    heading = np.zeros_like(x)
    width, offset = np.array([3.5]), np.array([1.0])  # 1 m of the 3.5 m towards the left lane done
    f0, length = lc.remaining(lc.LaneChangeModel(), width, offset, np.array([0.8]), np.array([10.0]))
    assert lc.smoothstep(f0)[0] == pytest.approx(1.0 / 3.5, abs=1e-3)
    # Rate estimate: T = W S'(f0) / r, clipped; L = v T (1 - f0).
    t_est = float(np.clip(3.5 * 6 * f0[0] * (1 - f0[0]) / 0.8, 2.0, 6.0))
    assert length[0] == pytest.approx(10.0 * t_est * (1 - f0[0]))
    X, Y = lc.shifted_path(x, y, heading, np.array([1.0]), width, f0, length)
    assert np.allclose(X, x)
    assert Y[0, 0] == pytest.approx(-(3.5 - 1.0), abs=1e-3)  # the vehicle: 2.5 m right of the target lane
    end = int(np.ceil(length[0]))
    assert np.all(Y[0, end:] == pytest.approx(0.0)) and np.all(np.diff(Y[0]) >= -1e-12)


def test_fit_logistic_recovers_coefficients():
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.normal(0.0, 1.0, 20000), rng.normal(0.0, 0.5, 20000)])
    beta = np.array([-2.0, 3.0, 1.0])
    y = (rng.random(20000) < lc.sigmoid(beta[0] + X @ beta[1:])).astype(float)
    got = lc.fit_logistic(X, y)
    assert np.allclose(got, beta, atol=0.2)
    p = lc.sigmoid(got[0] + X @ got[1:])
    fitted, base = lc.brier_nll(p, y), lc.brier_nll(np.full(len(y), y.mean()), y)
    assert fitted[0] < base[0] and fitted[1] < base[1]


def test_lane_change_summary_scores_the_offered_hypotheses():
    from services.prediction.quality import lane_change_summary

    samples = [
        {"lane_change_hypothesis": {"probability": 0.8, "true": True}},
        {"lane_change_hypothesis": {"probability": 0.4, "true": False}},
        {"lane_change_hypothesis": None},
        {},
    ]
    got = lane_change_summary(samples)
    assert got["offered"] == 2 and got["came_true"] == 1 and got["mean_p"] == pytest.approx(0.6)
    assert got["brier"] == pytest.approx((0.2**2 + 0.4**2) / 2)
    assert got["nll"] == pytest.approx(-(math.log(0.8) + math.log(0.6)) / 2)
    assert lane_change_summary([])["offered"] == 0


@pytest.mark.timeout(60)
def test_fit_on_a_short_multi_lane_run(town):
    from services.prediction.quality import fit_lane_change

    town("Town06")  # skips loudly when shared/maps/carla is absent
    fit = fit_lane_change(["merge_dense_traffic"], seconds=4.0)
    assert fit["candidates"] > 0
    assert set(fit["coefficients"]) == {"b0", "b_rate", "b_offset"}
    assert all(math.isfinite(v) for v in fit["coefficients"].values())
    # The (ridge 0.01) maximum-likelihood fit never has a worse NLL on its own data than the default
    # rule (up to the default's ridge penalty per sample) or the base rate (no penalty).
    m = lc.LaneChangeModel()
    slack = 0.5 * 0.01 * (m.b_rate**2 + m.b_offset**2) / fit["candidates"]
    assert fit["fitted"]["nll"] <= fit["current"]["nll"] + slack + 1e-9
    assert fit["fitted"]["nll"] <= fit["base_rate"]["nll"] + 1e-6
