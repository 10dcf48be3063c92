"""ScoreKeeper on the synthetic straight road: every Leaderboard rule from hand-built frames.

Unless said otherwise: a 200 m route along lane 1:0:-1 (y = -1.75) from x = 0, the ego box
4.5 m x 1.8 m driving +x at 10 m/s, i.e. 0.5 m per 0.05 s tick, so tick k puts it at x = 0.5 k.
"""

from __future__ import annotations

import math

import pytest

from schemas.session import Actor, TrafficLight
from services.simulator.scoring import ScoreKeeper, route_timeout


def keeper(straight_map, straight_route, length=200.0, **kwargs) -> ScoreKeeper:
    # Each test here checks one rule with hand-built frames, some of them off the road: without the
    # generated roadside buildings and poles (their layout collisions: test_scoring_layout.py).
    kwargs.setdefault("statics", False)
    return ScoreKeeper(straight_route(length), straight_map(), scenario="synthetic", seed=0, session="s", **kwargs)


def kinds(m) -> list[str]:
    return [i.kind for i in m.infractions]


def test_clean_drive_completes_at_99_percent_near_the_end(straight_map, straight_route, frame):
    sk = keeper(straight_map, straight_route)
    for k in range(0, 400):
        sk.update(frame(k, 0.5 * k))
        if sk.finished:
            break
    # RC must exceed 99 % (s > 198 m) with the ego within 10 m of the end: first at x = 198.5 (k = 397).
    assert k == 397 and sk.end == "completed"
    m = sk.metrics()
    assert (m.route_completion, m.infraction_penalty, m.driving_score) == (100.0, 1.0, 100.0)
    assert m.infractions == [] and m.end == "completed"
    assert m.stamp == pytest.approx(397 * 0.05) and m.route_length == pytest.approx(200.0)
    sk.update(frame(398, 199.0))  # ignored once finished
    assert sk.metrics().stamp == pytest.approx(397 * 0.05)


def test_within_10_m_of_the_end_is_not_enough_below_99_percent(straight_map, straight_route, frame):
    sk = keeper(straight_map, straight_route)
    for k in range(0, 391):  # up to x = 195 m: 5 m from the end but only 97.5 %
        sk.update(frame(k, 0.5 * k))
    for k in range(391, 420):
        sk.update(frame(k, 195.0, v=0.0))
    assert not sk.finished
    assert sk.metrics().route_completion == pytest.approx(97.5)


def test_long_route_is_100_percent_within_10_m_of_the_end(straight_map, straight_route, frame):
    # 1500 m at 20 m/s (1 m per tick): at x = 1491 m the ego is 9 m from the end with 99.4 % done.
    sk = keeper(straight_map, straight_route, length=1500.0)
    for k in range(0, 1492):
        sk.update(frame(k, float(k), v=20.0))
        if k == 1490:
            assert not sk.finished and sk.metrics().route_completion == pytest.approx(100 * 1490 / 1500)
    assert sk.end == "completed" and sk.metrics().route_completion == 100.0


def test_no_infractions_scores_ds_equal_rc(straight_map, straight_route, frame):
    sk = keeper(straight_map, straight_route)
    for k in range(0, 201):  # to x = 100 m, then the session stops
        sk.update(frame(k, 0.5 * k))
    running = sk.metrics()
    assert running.end == "running" and running.route_completion == pytest.approx(50.0)
    m = sk.close()
    assert m.end == "aborted" and m.infraction_penalty == 1.0
    assert m.driving_score == pytest.approx(m.route_completion) == pytest.approx(50.0)
    assert m.distance_driven == pytest.approx(100.0)


def test_pedestrian_and_red_light_give_ip_035(straight_map, straight_route, frame):
    # A 0.5 m pedestrian standing on the lane at x = 50; a red light with its stop line at x = 100.
    ped = Actor(id="ped1", kind="pedestrian", x=50.0, y=-1.75, yaw=0.0, length=0.5, width=0.5)
    light = TrafficLight(id="tl1", state="red", x=100.0, y=-5.0, stop_x=[100.0], stop_y=[-1.75], lanes=["1:0:-1"])
    sk = keeper(straight_map, straight_route)
    for k in range(0, 400):
        sk.update(frame(k, 0.5 * k, actors=[ped], lights=[light]))
    m = sk.metrics()
    assert kinds(m) == ["collision_pedestrian", "red_light"]
    ped_hit, red = m.infractions
    # Front bumper x + 2.25 touches the pedestrian's back 49.75 at x = 47.5 (k = 95); the contact
    # lasts to x = 52.5 (11 ticks) and counts once.
    assert ped_hit.stamp == pytest.approx(95 * 0.05) and ped_hit.actor == "ped1" and ped_hit.penalty == 0.5
    # The Leaderboard's tail segment [x - 3.25, x - 1.8] first holds the line x = 100 at x = 102 (k = 204).
    assert red.stamp == pytest.approx(204 * 0.05) and red.actor == "tl1" and red.penalty == 0.7
    assert m.infraction_penalty == pytest.approx(0.35)
    assert m.route_completion == 100.0 and m.driving_score == pytest.approx(35.0)


@pytest.mark.parametrize(
    ("kind", "expected", "factor"),
    [
        ("pedestrian", "collision_pedestrian", 0.50),
        ("vehicle", "collision_vehicle", 0.60),
        ("cyclist", "collision_vehicle", 0.60),
        ("static", "collision_layout", 0.65),
    ],
)
def test_collision_kinds_and_factors(straight_map, straight_route, frame, kind, expected, factor):
    other = Actor(id="a", kind=kind, x=50.0, y=-1.75, yaw=0.3, length=1.0, width=1.0)
    sk = keeper(straight_map, straight_route)
    for k in range(0, 201):
        sk.update(frame(k, 0.5 * k, actors=[other]))
    m = sk.metrics()
    assert kinds(m) == [expected] and m.infraction_penalty == pytest.approx(factor)


def test_no_contact_beside_an_actor(straight_map, straight_route, frame):
    # A car in the opposite lane (y = +1.75): boxes 1.8 m wide, centres 3.5 m apart.
    car = Actor(id="car", kind="vehicle", x=50.0, y=1.75, yaw=math.pi)
    sk = keeper(straight_map, straight_route)
    for k in range(0, 201):
        sk.update(frame(k, 0.5 * k, actors=[car]))
    assert sk.metrics().infractions == []


def test_repeated_contact_with_the_same_actor_counts_once(straight_map, straight_route, frame):
    # Bump a parked car (rear at 57.75, contact from x = 55.5), back off to x = 50, bump again 1.2 s later.
    car = Actor(id="car", kind="vehicle", x=60.0, y=-1.75, yaw=0.0)
    forward = [0.5 * i for i in range(113)]  # to x = 56
    back = [56.0 - 0.5 * i for i in range(1, 13)]  # to x = 50
    sk = keeper(straight_map, straight_route)
    for k, x in enumerate(forward + back + forward[100:]):
        sk.update(frame(k, x, v=-10.0 if 113 <= k < 125 else 10.0, actors=[car]))
    m = sk.metrics()
    assert kinds(m) == ["collision_vehicle"] and m.infraction_penalty == pytest.approx(0.6)


def test_same_place_after_the_id_memory_still_counts_once(straight_map, straight_route, frame):
    # Keep pushing against the car for 6.4 s: the last id is forgotten after 5 s, but the ego
    # stays within 3 m of where the contact was counted, so the area rule hides the rest.
    car = Actor(id="car", kind="vehicle", x=60.0, y=-1.75, yaw=0.0)
    sk = keeper(straight_map, straight_route)
    for k in range(0, 240):
        x = min(55.5, 0.5 * k)
        sk.update(frame(k, x, v=0.0 if x == 55.5 else 10.0, actors=[car]))
    assert kinds(sk.metrics()) == ["collision_vehicle"]


def test_dragging_a_pedestrian_counts_again_after_5_s(straight_map, straight_route, frame):
    # The pedestrian stays pinned to the bumper for 8 s: the id is remembered 5 s and the places
    # are left behind, so the Leaderboard counts the contact again once, at t = 5.1 s.
    sk = keeper(straight_map, straight_route)
    for k in range(0, 161):
        x = 0.5 * k
        ped = Actor(id="ped", kind="pedestrian", x=x + 2.3, y=-1.75, yaw=0.0, v=10.0, length=0.5, width=0.5)
        sk.update(frame(k, x, actors=[ped]))
    m = sk.metrics()
    assert kinds(m) == ["collision_pedestrian", "collision_pedestrian"]
    assert m.infractions[0].stamp == 0.0 and 5.0 < m.infractions[1].stamp <= 5.15 + 1e-9
    assert m.infraction_penalty == pytest.approx(0.25)


def test_two_actors_are_two_collisions(straight_map, straight_route, frame):
    cars = [Actor(id=f"c{i}", kind="vehicle", x=x, y=-1.75, yaw=0.0, length=1.0) for i, x in enumerate((40.0, 80.0))]
    sk = keeper(straight_map, straight_route)
    for k in range(0, 201):
        sk.update(frame(k, 0.5 * k, actors=cars))
    m = sk.metrics()
    assert [i.actor for i in m.infractions] == ["c0", "c1"] and m.infraction_penalty == pytest.approx(0.36)


@pytest.mark.parametrize(
    "light",
    [
        TrafficLight(id="g", state="green", x=100.0, y=-5.0, stop_x=[100.0], stop_y=[-1.75], lanes=["1:0:-1"]),
        TrafficLight(id="y", state="yellow", x=100.0, y=-5.0, stop_x=[100.0], stop_y=[-1.75], lanes=["1:0:-1"]),
        # red for the opposite lane only
        TrafficLight(id="o", state="red", x=100.0, y=5.0, stop_x=[100.0], stop_y=[1.75], lanes=["1:0:1"]),
    ],
)
def test_no_red_light_infraction(straight_map, straight_route, frame, light):
    sk = keeper(straight_map, straight_route)
    for k in range(0, 260):
        sk.update(frame(k, 0.5 * k, lights=[light]))
    assert sk.metrics().infractions == []


def test_red_light_turning_red_after_the_ego_is_through_is_no_infraction(straight_map, straight_route, frame):
    sk = keeper(straight_map, straight_route)
    for k in range(0, 260):
        # The tail segment spans the line for x in [101.8, 103.25]; the light turns red at x = 103.5.
        state = "red" if 0.5 * k >= 103.5 else "green"
        light = TrafficLight(id="tl", state=state, x=100.0, y=-5.0, stop_x=[100.0], stop_y=[-1.75], lanes=["1:0:-1"])
        sk.update(frame(k, 0.5 * k, lights=[light]))
    assert sk.metrics().infractions == []


def test_fast_pass_of_a_red_light_is_seen(straight_map, straight_route, frame):
    # 60 m/s, x = 3 k + 2: x = 101 and 104 straddle [101.8, 103.25], where the 1.45 m tail segment
    # holds the line; the segment stretched over the gap between ticks still sees the run.
    light = TrafficLight(id="tl", state="red", x=100.0, y=-5.0, stop_x=[100.0], stop_y=[-1.75], lanes=["1:0:-1"])
    sk = keeper(straight_map, straight_route)
    for k in range(0, 60):
        sk.update(frame(k, 3.0 * k + 2.0, v=60.0, lights=[light]))
    assert kinds(sk.metrics()) == ["red_light"]


def test_deviation_ends_the_route_with_rc_frozen(straight_map, straight_route, frame):
    sk = keeper(straight_map, straight_route)
    for k in range(0, 121):  # on the lane to x = 60
        sk.update(frame(k, 0.5 * k))
    for j in range(1, 40):  # then drift away 1 m per tick while going on 0.5 m
        sk.update(frame(120 + j, 60.0 + 0.5 * j, -1.75 - j))
    for k in range(160, 400):  # coming back changes nothing
        sk.update(frame(k, 0.5 * k - 5.0))
    m = sk.metrics()
    # 30 m off at j = 30 ends it; progress counted up to j = 29 (x = 74.5): RC = 37.25 %.
    assert m.end == "deviated" and m.route_completion == pytest.approx(37.25)
    assert m.infractions[0].kind == "route_deviation" and m.infractions[0].stamp == pytest.approx(150 * 0.05)
    # Off the driving lanes (more than 1.75 + 1.3 m from the lane centre) from j = 4: 26 ticks of
    # 0.5 m = 13 m of the 74.5 m driven -> IP = 1 - 13 / 74.5, DS = 37.25 * 61.5 / 74.5 = 30.75.
    assert kinds(m) == ["route_deviation", "outside_route_lanes"]
    assert m.infraction_penalty == pytest.approx(61.5 / 74.5)
    assert m.driving_score == pytest.approx(30.75)


def test_driving_30_percent_of_the_route_15_m_off_it_is_a_deviation(straight_map, straight_route, frame):
    # 20 m beside the route: the progress made counts as off-route; above 30 % of 200 m = 60 m
    # (x = 60.5, k = 121) the route ends.  Off the lanes all along, so IP = 1 - 100 % = 0.
    sk = keeper(straight_map, straight_route)
    for k in range(0, 200):
        sk.update(frame(k, 0.5 * k, -21.75))
        if sk.finished:
            break
    m = sk.metrics()
    assert k == 121 and m.end == "deviated" and m.route_completion == pytest.approx(30.25)
    assert m.infraction_penalty == 0.0 and m.driving_score == 0.0


def test_blocked_after_180_s_standing(straight_map, straight_route, frame):
    sk = keeper(straight_map, straight_route, length=400.0)  # timeout int(0.8 * 400 + 5) = 325 s
    for k in range(0, 41):  # to x = 20 m at t = 2.0 s, the last tick above 0.1 m/s
        sk.update(frame(k, 0.5 * k))
    k = 41
    while not sk.finished and k < 5000:
        sk.update(frame(k, 20.0, v=0.05))
        if k * 0.05 < 181.9:
            assert not sk.finished
        k += 1
    m = sk.metrics()
    assert m.end == "blocked" and kinds(m) == ["agent_blocked"]
    assert 182.0 - 1e-6 < m.infractions[0].stamp <= 182.05 + 1e-6  # first tick more than 180 s after 2.0 s
    assert m.route_completion == pytest.approx(5.0) and m.infraction_penalty == 1.0


def test_route_timeout_default_and_given(straight_map, straight_route, frame):
    assert route_timeout(200.0) == 165.0 and route_timeout(89.4) == 76.0
    sk = keeper(straight_map, straight_route)
    assert sk.timeout_s == 165.0
    k = 0
    while not sk.finished and k < 4000:  # creep at 0.2 m/s: never blocked, never done
        sk.update(frame(k, 0.01 * k, v=0.2))
        k += 1
    m = sk.metrics()
    assert m.end == "timeout" and kinds(m) == ["route_timeout"]
    assert m.sim_time == pytest.approx(165.0, abs=0.051)
    assert m.route_completion == pytest.approx(100 * 0.01 * (k - 1) / 200) and m.infraction_penalty == 1.0

    quick = keeper(straight_map, straight_route, timeout_s=2.0)
    for k in range(0, 100):
        quick.update(frame(k, 0.5 * k))
    assert quick.end == "timeout" and quick.metrics().sim_time == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("y_aside", "ip"),
    [
        (1.75, 0.75),  # in the opposite-direction lane: wrong lane
        (-5.75, 0.75),  # 4 m off the lane centre > 1.75 + 1.3: off the driving lanes
        (-4.75, 1.0),  # 3 m off: still within the allowance
    ],
)
def test_outside_route_lanes_penalises_the_share_driven_outside(straight_map, straight_route, frame, y_aside, ip):
    # Aside for 50 < x <= 75 (ticks k = 101..150): 25 m of the 100 m driven, 25 % -> IP = 0.75.
    sk = keeper(straight_map, straight_route)
    for k in range(0, 201):
        x = 0.5 * k
        sk.update(frame(k, x, y_aside if 50.0 < x <= 75.0 else -1.75))
    m = sk.close()
    assert m.route_completion == pytest.approx(50.0)  # RC untouched: the Leaderboard puts it in IP
    assert m.infraction_penalty == pytest.approx(ip)
    assert m.driving_score == pytest.approx(50.0 * ip)
    if ip < 1.0:
        (event,) = m.infractions
        assert event.kind == "outside_route_lanes" and event.penalty == pytest.approx(0.75)
        assert "25.00%" in event.detail
