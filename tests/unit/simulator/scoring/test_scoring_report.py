"""Aggregation over routes, infractions per km, the Leaderboard results JSON and the Table I printout."""

from __future__ import annotations

import json

import pytest

from schemas.session import Infraction, Metrics
from services.simulator.scoring import aggregate, format_table, infractions_per_km, results_json
from services.simulator.scoring.report import table_rows


def _inf(kind: str, penalty: float = 1.0) -> Infraction:
    return Infraction(kind=kind, stamp=1.0, x=0.0, y=0.0, penalty=penalty, detail=f"{kind} happened")


def _metrics(scenario: str, seed: int, rc: float, length: float, infractions=(), end="completed") -> Metrics:
    ip = 1.0
    for i in infractions:
        ip *= i.penalty
    return Metrics(
        session=f"{scenario}-{seed}",
        scenario=scenario,
        seed=seed,
        stamp=10.0,
        route_completion=rc,
        infraction_penalty=ip,
        driving_score=rc * ip,
        route_length=length,
        distance_driven=rc / 100 * length,
        end=end,
        infractions=list(infractions),
        sim_time=10.0,
        wall_time=2.0,
    )


# Route A: 1000 m, half driven (0.5 km), one pedestrian hit, deviated.
# Route B: 2000 m, completed (2 km), two red lights.
A = _metrics("town", 0, 50.0, 1000.0, [_inf("collision_pedestrian", 0.5), _inf("route_deviation")], end="deviated")
B = _metrics("town", 0, 100.0, 2000.0, [_inf("red_light", 0.7), _inf("red_light", 0.7)])


def test_infractions_per_km_total_and_leaderboard():
    total = infractions_per_km([A, B])  # all infractions / 2.5 km driven
    assert total["collision_pedestrian"] == pytest.approx(1 / 2.5)
    assert total["red_light"] == pytest.approx(2 / 2.5)
    assert total["route_deviation"] == pytest.approx(0.4) and total["agent_blocked"] == 0.0
    lb = infractions_per_km([A, B], method="leaderboard")  # sum of per-route rates
    assert lb["collision_pedestrian"] == pytest.approx(1 / 0.5)
    assert lb["red_light"] == pytest.approx(2 / 2.0)
    assert set(total) == set(lb) and len(total) == 9


def test_a_route_not_driven_counts_as_1_m():
    stuck = _metrics("town", 0, 0.0, 500.0, [_inf("collision_vehicle", 0.6)], end="blocked")
    assert infractions_per_km([stuck])["collision_vehicle"] == pytest.approx(1000.0)


def test_aggregate_means_and_per_km():
    agg = aggregate([A, B])
    # DS: A = 50 * 0.5 = 25, B = 100 * 0.49 = 49 -> 37; RC 75; IP (0.5 + 0.49) / 2.
    assert agg["driving_score"] == pytest.approx(37.0)
    assert agg["route_completion"] == pytest.approx(75.0)
    assert agg["infraction_penalty"] == pytest.approx(0.495)
    assert agg["km_driven"] == pytest.approx(2.5) and agg["routes"] == 2
    assert agg["red_light"] == pytest.approx(0.8)
    assert aggregate([])["driving_score"] == 0.0


def test_results_json_has_the_leaderboard_shape():
    data = results_json([A, B], route_ids=["RouteScenario_0", "RouteScenario_1"], sensors=["carla_camera"])
    json.dumps(data)  # plain JSON types only
    assert set(data) == {"_checkpoint", "entry_status", "eligible", "labels", "sensors", "values"}
    checkpoint = data["_checkpoint"]
    assert checkpoint["progress"] == [2, 2]
    rec_a, rec_b = checkpoint["records"]
    assert rec_a["route_id"] == "RouteScenario_0" and rec_a["index"] == 0
    assert rec_a["status"] == "Failed - Agent deviated from the route" and rec_b["status"] == "Completed"
    assert rec_a["scores"] == {"score_route": 50.0, "score_penalty": 0.5, "score_composed": 25.0}
    assert rec_a["infractions"]["collisions_pedestrian"] == ["collision_pedestrian happened"]
    assert rec_a["infractions"]["route_dev"] == ["route_deviation happened"]
    assert len(rec_b["infractions"]["red_light"]) == 2
    assert set(rec_a["infractions"]) == {
        "collisions_pedestrian",
        "collisions_vehicle",
        "collisions_layout",
        "red_light",
        "stop_infraction",
        "outside_route_lanes",
        "route_dev",
        "route_timeout",
        "vehicle_blocked",
    }
    assert rec_a["meta"] == {"duration_system": 2.0, "duration_game": 10.0, "route_length": 1000.0}
    g = checkpoint["global_record"]
    assert g["route_id"] == -1 and g["status"] == "Failed"
    assert g["scores"]["score_composed"] == pytest.approx(37.0)
    assert g["scores_std_dev"]["score_route"] == pytest.approx(35.35533906)  # sqrt((25^2 + 25^2) / 1)
    assert g["infractions"]["collisions_pedestrian"] == pytest.approx(2.0)  # the Leaderboard's sum of rates
    assert g["meta"]["exceptions"] == [("RouteScenario_0", 0, "Failed - Agent deviated from the route")]
    assert data["labels"][:3] == ["Avg. driving score", "Avg. route completion", "Avg. infraction penalty"]
    assert len(data["labels"]) == len(data["values"]) == 12
    assert data["values"][:4] == ["37.000", "75.000", "0.495", "2.000"]
    assert data["entry_status"] == "Finished with agent errors" and data["eligible"] is True
    single = results_json([B])
    assert single["_checkpoint"]["global_record"]["scores_std_dev"]["score_route"] == "NaN"
    assert single["entry_status"] == "Finished"


def test_table_mean_and_spread_over_seeds():
    # Scenario "s": seed 0 DS 80, seed 1 DS 60 (one route each) -> 70 ± 14.1; RC 100 ± 0.
    runs = [
        _metrics("s", 0, 100.0, 1000.0, [_inf("collision_layout", 0.8)]),
        _metrics("s", 1, 100.0, 1000.0, [_inf("collision_vehicle", 0.6)]),
        _metrics("t", 0, 50.0, 1000.0),
    ]
    rows = {r["scenario"]: r for r in table_rows(runs)}
    assert set(rows) == {"s", "t", "all"} and rows["s"]["seeds"] == 2
    assert rows["s"]["driving_score"] == pytest.approx((70.0, 14.1421356))
    assert rows["s"]["route_completion"] == pytest.approx((100.0, 0.0))
    assert rows["s"]["collision_vehicle"] == pytest.approx((0.5, 0.7071068))  # 0 and 1 per km
    assert rows["t"]["driving_score"] == (50.0, 0.0)
    text = format_table(runs)
    header = text.splitlines()[0]
    for column in ("Scenario", "DS", "RC", "IP", "Ped/km", "Veh/km", "Lay/km", "Red/km", "Dev/km", "Block/km"):
        assert column in header
    assert "70.0 ± 14.1" in text and len(text.splitlines()) == 5
