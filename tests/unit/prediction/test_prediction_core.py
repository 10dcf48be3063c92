"""Matching, branch paths, rollouts and the Predictor on Town01 (paper Section III-D)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from schemas.session import Actor
from services.prediction.paths import branch_paths
from services.prediction.rollout import constant_velocity, padded_paths, pure_pursuit, travelled


def _two_way_lane(g):
    """(lane index of a right lane, lane index of its opposite left lane), same road and section."""
    for li, key in enumerate(g.lane_keys):
        if key.lane == -1 and g.lane_length[li] > 30:
            other = key._replace(lane=1)
            if other in g._key_index:
                return li, g.lane_index(other)
    raise AssertionError("no two-way road")


def _approaches(town01, g):
    """Non-junction lanes of Town01 with several follow successors (junction approaches)."""
    out = []
    for key in g.lane_keys:
        succ = [s for s, d in town01.graph.succ[key].items() if d["kind"] == "follow"]
        if not town01.lanes[key].in_junction and len(succ) >= 2:
            out.append((g.lane_index(key), {g.lane_index(s) for s in succ}))
    assert out
    return out


def test_match_is_heading_aware(graph01, predictor01):
    g, m = graph01, predictor01.matcher
    right, left = _two_way_lane(g)
    node = int(g.lane_first[right] + (g.lane_first[right + 1] - g.lane_first[right]) // 2)
    x, y, h = float(g.x[node]), float(g.y[node]), float(g.heading[node])
    assert g.lane[m.match(x, y, h)] == right
    # Same spot facing the other way: the opposite lane, never the wrong-direction one.
    back = m.match(x, y, h + math.pi)
    assert back is not None and g.lane[back] == left
    assert abs(math.remainder(float(g.heading[back]) - (h + math.pi), math.tau)) <= math.radians(60)
    # 70 deg off: no lane within +-60 deg here.
    assert m.match(x, y, h + math.radians(90)) is None
    assert m.match(x + 1e4, y, h) is None
    assert m.match(math.nan, y, h) is None


def test_branch_path_lengths(graph01):
    g = graph01
    rng = np.random.default_rng(1)
    for node in rng.choice(g.n_nodes, 40, replace=False):
        for d in (5.0, 30.0, 80.0):
            paths = branch_paths(g, int(node), d)
            assert paths and abs(sum(p.probability for p in paths) - 1.0) < 1e-9
            for p in paths:
                assert p.nodes[0] == node
                seg = np.hypot(np.diff(g.x[p.nodes]), np.diff(g.y[p.nodes])).sum()
                assert abs(seg - p.length) < 0.1 * len(p.lanes) + 1e-6
                dead_end = not g.lane_successors[p.lanes[-1]]
                assert d - 1e-6 <= p.length <= d + g.step + 0.5 or dead_end


def test_pure_pursuit_tracks_curve(graph01):
    g = graph01
    curv = [
        (abs(math.remainder(float(g.heading[g.lane_last[i]] - g.heading[g.lane_first[i]]), math.tau)), i)
        for i in range(len(g.lane_keys))
    ]
    _, lane = max(curv)  # the sharpest turn (a junction connector, ~90 deg)
    start = int(g.lane_first[lane])
    path = branch_paths(g, start, 40.0)[0]
    X, Y, _ = padded_paths([g.x[path.nodes]], [g.y[path.nodes]], g.step, extra=30)
    for v in (3.0, 6.0):
        n = round(travelled(v, 0.0, 5.0) / v / 0.1)
        xs, ys, _ = pure_pursuit(
            X,
            Y,
            np.array([g.x[start]]),
            np.array([g.y[start]]),
            np.array([g.heading[start]]),
            np.array([v]),
            np.array([0.0]),
            n,
            0.1,
        )
        fine = np.linspace(0, path.length, int(path.length / 0.05))
        s = np.concatenate(([0], np.cumsum(np.hypot(np.diff(X[0]), np.diff(Y[0])))))
        tree = cKDTree(np.column_stack([np.interp(fine, s, X[0]), np.interp(fine, s, Y[0])]))
        inside = np.hypot(xs[0] - g.x[start], ys[0] - g.y[start]) < path.length - 5
        dist, _ = tree.query(np.column_stack([xs[0][inside], ys[0][inside]]))
        assert dist.max() < 0.6, (v, dist.max())


def test_junction_hypotheses_cover_every_exit(town01, graph01, predictor01, frame):
    g = graph01
    for lane, exits in _approaches(town01, g):
        node = max(int(g.lane_first[lane]), int(g.lane_last[lane]) - 8)
        actor = Actor(
            id="car", kind="vehicle", x=float(g.x[node]), y=float(g.y[node]), yaw=float(g.heading[node]), v=6.0
        )
        preds = predictor01.predict(frame(actor))["car"]
        paths = predictor01.last_paths["car"]
        assert {p.lanes[1] for p in paths if len(p.lanes) > 1} == exits
        assert len(preds) == len(paths) >= len(exits)
        assert abs(sum(p.probability for p in preds) - 1.0) < 1e-9
        # Geometrically too: each exit's midpoint lies near some rollout.
        for j in exits:
            mid = (g.lane_first[j] + g.lane_last[j]) // 2
            gap = min(np.hypot(np.array(p.x) - g.x[mid], np.array(p.y) - g.y[mid]).min() for p in preds)
            assert gap < 1.5


def test_turn_weighting_penalises_sharp_turns_at_speed(town01, graph01, predictor01, frame):
    g = graph01
    lane, _ = _approaches(town01, g)[0]
    node = int(g.lane_last[lane]) - 3
    fast = branch_paths(g, node, 60.0, speed=15.0)
    flat = branch_paths(g, node, 60.0, speed=15.0, turn_weighting=False)
    assert np.allclose([p.probability for p in flat], 1.0 / len(flat))
    sharp = {
        j: abs(math.remainder(float(g.heading[g.lane_last[j]] - g.heading[g.lane_first[j]]), math.tau))
        for j in {p.lanes[1] for p in fast}
    }
    by_lane = {p.lanes[1]: p.probability for p in fast}
    straightest, sharpest = min(sharp, key=sharp.get), max(sharp, key=sharp.get)
    assert by_lane[straightest] > by_lane[sharpest]


def test_predictions_shape_and_probabilities(predictor01):
    from services.prediction.bench import make_frame

    gt = make_frame(predictor01, 50, 50, seed=3)
    out = predictor01.predict(gt, horizon=5.0, dt=0.1)
    assert set(out) == {a.id for a in gt.actors}
    by_id = {a.id: a for a in gt.actors}
    for aid, preds in out.items():
        assert 1 <= len(preds) <= 8
        assert abs(sum(p.probability for p in preds) - 1.0) < 1e-9
        for p in preds:
            assert len(p.x) == len(p.y) == len(p.yaw) == 51 and p.dt == 0.1
            assert (p.x[0], p.y[0], p.yaw[0]) == (by_id[aid].x, by_id[aid].y, by_id[aid].yaw)
            assert np.all(np.isfinite(p.x)) and np.all(np.isfinite(p.y))
    assert predictor01.stats["vehicle"] == 50 and predictor01.stats["pedestrian"] == 50


def test_stopped_vehicle(graph01, predictor01, frame):
    g = graph01
    node = int(g.lane_first[0] + 2)
    car = Actor(id="c", kind="vehicle", x=float(g.x[node]), y=float(g.y[node]), yaw=float(g.heading[node]), v=0.1)
    preds = predictor01.predict(frame(car))["c"]
    assert [p.probability for p in preds] == [0.95, 0.05]
    assert set(preds[0].x) == {car.x} and set(preds[0].y) == {car.y}
    moved = math.hypot(preds[1].x[-1] - car.x, preds[1].y[-1] - car.y)
    assert moved > 5.0
    assert predictor01.stats["stopped"] == 1


def test_pedestrians_and_cyclists_constant_velocity(predictor01, frame):
    ped = Actor(id="p", kind="pedestrian", x=1.0, y=2.0, yaw=0.5, v=1.5)
    bike = Actor(id="b", kind="cyclist", x=-3.0, y=4.0, yaw=-2.0, v=5.0)
    out = predictor01.predict(frame(ped, bike), horizon=4.0, dt=0.2)
    for a in (ped, bike):
        (p,) = out[a.id]
        t = np.arange(21) * 0.2
        assert p.probability == 1.0 and len(p.x) == 21
        assert np.allclose(p.x, a.x + a.v * t * math.cos(a.yaw))
        assert np.allclose(p.y, a.y + a.v * t * math.sin(a.yaw))
        assert np.allclose(p.yaw, a.yaw)
    xs, _, _ = constant_velocity(np.array([0.0]), np.array([0.0]), np.array([0.0]), np.array([2.0]), 10, 0.1)
    assert np.isclose(xs[0, -1], 2.0)


def test_bad_input_never_raises(predictor01, frame, caplog):
    actors = [
        Actor(id="nan", kind="vehicle", x=math.nan, y=0.0, yaw=0.0, v=3.0),
        Actor(id="inf", kind="pedestrian", x=0.0, y=0.0, yaw=0.0, v=math.inf),
        Actor(id="ufo", kind="ufo", x=0.0, y=0.0, yaw=0.0),  # type: ignore[arg-type]
        Actor(id="far", kind="vehicle", x=1e5, y=1e5, yaw=0.3, v=4.0),
        Actor(id="box", kind="static", x=1.0, y=1.0, yaw=0.0),
    ]
    out = predictor01.predict(frame(*actors))
    assert set(out) == {"far", "box"}
    st = predictor01.stats
    assert (st["skipped_nan"], st["skipped_kind"], st["off_map"], st["static"]) == (2, 1, 1, 1)
    (far,) = out["far"]
    assert np.isclose(far.x[-1], 1e5 + 20.0 * math.cos(0.3))
    assert "skipped 3 actors" in caplog.text
    assert predictor01.predict(frame(), horizon=math.nan) == {}
    assert predictor01.stats["bad_request"] == 1
    assert predictor01.predict(frame()) == {}


def test_travelled_distance():
    assert travelled(10.0, 0.0, 5.0) == 50.0
    assert travelled(10.0, -4.0, 5.0) == 12.5  # stops after 2.5 s
    assert travelled(0.0, -1.0, 5.0) == 0.0
    assert np.isclose(travelled(2.0, 1.0, 4.0), 16.0)


def test_bench_returns_timings(town01_path):
    from services.prediction.bench import bench

    r = bench(town01_path, vehicles=10, pedestrians=10, repeats=3, use_cache=False)
    assert r["median_ms"] > 0 and r["stats"]["vehicle"] == 10


def _straight_run(g, length=60.0):
    """(lane, first node) of a lane with at least ``length`` m of nearly straight centreline."""
    for li in range(len(g.lane_keys)):
        a = int(g.lane_first[li])
        if g.lane_length[li] >= length + 5:
            h = np.unwrap(g.heading[a : a + int(length)])
            if np.ptp(h) < 0.02:
                return li, a
    raise AssertionError("no straight lane")


def _car(g, node, v, a=0.0, name="car"):
    return Actor(id=name, kind="vehicle", x=float(g.x[node]), y=float(g.y[node]), yaw=float(g.heading[node]), v=v, a=a)


def _travel(p):
    return float(np.sum(np.hypot(np.diff(p.x), np.diff(p.y))))


def test_vehicle_brakes_for_a_standing_leader(graph01, predictor01, frame):
    g = graph01
    _, a = _straight_run(g)
    car, leader = _car(g, a + 2, 8.0), _car(g, a + 32, 0.0, name="lead")
    p = max(predictor01.predict(frame(car, leader))["car"], key=lambda h: h.probability)
    assert _travel(p) < 30.0 - 2.0  # stops behind the leader instead of running into it
    alone = max(predictor01.predict(frame(car))["car"], key=lambda h: h.probability)
    assert _travel(alone) > 35.0


def test_vehicle_stops_at_a_red_light_but_not_at_green(graph01, predictor01, frame):
    from schemas.session import TrafficLight

    g = graph01
    li, a = _straight_run(g)
    key = g.lane_keys[li]
    line = a + 40
    lane = f"{key.road}:{key.section}:{key.lane}"
    car = _car(g, a + 2, 8.0)
    for state, stops in (("red", True), ("green", False)):
        light = TrafficLight(
            id="tl", state=state, x=0.0, y=0.0, stop_x=[float(g.x[line])], stop_y=[float(g.y[line])], lanes=[lane]
        )
        gt = frame(car)
        gt.traffic_lights = [light]
        p = max(predictor01.predict(gt)["car"], key=lambda h: h.probability)
        assert (_travel(p) < 38.0 - 0.5 * car.length) == stops, state


def test_crawling_vehicle_gets_a_hold_and_a_move_off_hypothesis(graph01, predictor01, frame):
    g = graph01
    _, a = _straight_run(g)
    preds = predictor01.predict(frame(_car(g, a + 2, 1.5)))["car"]
    assert predictor01.stats["crawling"] == 1
    travels = sorted(_travel(p) for p in preds)
    assert travels[0] < 1.5 * 5.0 + 1.0  # keeps crawling
    assert travels[-1] > 15.0  # moves off towards the lane's speed
    assert abs(sum(p.probability for p in preds) - 1.0) < 1e-9


def test_stop_signs_come_from_the_map(predictor01, cache_dir):
    from services.prediction import Predictor
    from tests.unit.prediction.conftest import _load, _town_path

    assert not predictor01.stop_sign_nodes.any()  # Town01 has traffic lights but no stop signs
    _town_path("Town10HD")
    town10 = _load("Town10HD")
    pred = Predictor(town10, cache_dir=str(cache_dir))
    g, nodes = pred.graph, np.flatnonzero(pred.stop_sign_nodes)
    assert len(nodes) >= 2
    in_junction = {lane.key: lane.in_junction for lane in town10.lanes.values()}
    for node in nodes:  # each one is the entry node of a junction connector
        lane = int(g.lane[node])
        assert node == g.lane_first[lane] and in_junction[g.lane_keys[lane]]
