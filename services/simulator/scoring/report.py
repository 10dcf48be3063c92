"""Aggregation over routes: means, infractions per km, the Leaderboard results JSON, a Table I printout.

Leaderboard 1.0 (statistics_manager.compute_global_statistics) averages DS, RC and IP over
routes and reports infractions per km, where a route's km are the part of it driven:
``max(RC / 100 x route length / 1000, 0.001)``.  Two ways of combining routes exist:

* ``"total"`` (default) - all infractions / all km driven; the fix proposed in
  carla-simulator/leaderboard issue #117 and what result parsers of published work use;
* ``"leaderboard"`` - the released Leaderboard 1.0 code (after PR #76): the sum over
  routes of each route's count / km.

:func:`results_json` writes the Leaderboard's checkpoint file shape (``_checkpoint`` with
``records`` / ``global_record`` / ``progress``, ``values``, ``labels``, ``entry_status``,
``eligible``, ``sensors``).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Sequence
from typing import Literal

from schemas.session import INFRACTION_KINDS, Metrics

PerKmMethod = Literal["total", "leaderboard"]

# Our infraction kinds -> the Leaderboard record keys.
LEADERBOARD_KEYS: dict[str, str] = {
    "collision_pedestrian": "collisions_pedestrian",
    "collision_vehicle": "collisions_vehicle",
    "collision_layout": "collisions_layout",
    "red_light": "red_light",
    "stop_sign": "stop_infraction",
    "outside_route_lanes": "outside_route_lanes",
    "route_deviation": "route_dev",
    "route_timeout": "route_timeout",
    "agent_blocked": "vehicle_blocked",
}
# save_global_record: the order of ``values`` and their ``labels``.
RESULT_LABELS: tuple[tuple[str, str], ...] = (
    ("score_composed", "Avg. driving score"),
    ("score_route", "Avg. route completion"),
    ("score_penalty", "Avg. infraction penalty"),
    ("collisions_pedestrian", "Collisions with pedestrians"),
    ("collisions_vehicle", "Collisions with vehicles"),
    ("collisions_layout", "Collisions with layout"),
    ("red_light", "Red lights infractions"),
    ("stop_infraction", "Stop sign infractions"),
    ("outside_route_lanes", "Off-road infractions"),
    ("route_dev", "Route deviations"),
    ("route_timeout", "Route timeouts"),
    ("vehicle_blocked", "Agent blocked"),
)
# Table I: (header, aggregate key); per-km columns use the infraction kind.
TABLE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("DS", "driving_score"),
    ("RC", "route_completion"),
    ("IP", "infraction_penalty"),
    ("Ped/km", "collision_pedestrian"),
    ("Veh/km", "collision_vehicle"),
    ("Lay/km", "collision_layout"),
    ("Red/km", "red_light"),
    ("Dev/km", "route_deviation"),
    ("Block/km", "agent_blocked"),
)
_FAILURES = {"deviated": "Agent deviated from the route", "blocked": "Agent got blocked", "timeout": "Agent timed out"}


def km_driven(m: Metrics) -> float:
    """The Leaderboard's km of a route: RC / 100 x route length / 1000, at least 1 m."""
    return max(m.route_completion / 100.0 * m.route_length / 1000.0, 0.001)


def infraction_counts(m: Metrics) -> dict[str, int]:
    """Infractions of a route per kind (every kind present, zeros included)."""
    counts = dict.fromkeys(INFRACTION_KINDS, 0)
    for inf in m.infractions:
        counts[inf.kind] += 1
    return counts


def infractions_per_km(metrics_list: Iterable[Metrics], *, method: PerKmMethod = "total") -> dict[str, float]:
    """Infractions per km driven, per kind, over routes (see the module doc for ``method``)."""
    routes = list(metrics_list)
    rates = dict.fromkeys(INFRACTION_KINDS, 0.0)
    if not routes:
        return rates
    if method == "total":
        km = sum(km_driven(m) for m in routes)
        for m in routes:
            for kind, n in infraction_counts(m).items():
                rates[kind] += n / km
    elif method == "leaderboard":
        for m in routes:
            km = km_driven(m)
            for kind, n in infraction_counts(m).items():
                rates[kind] += n / km
    else:
        raise ValueError(f"unknown per-km method {method!r}")
    return rates


def aggregate(metrics_list: Iterable[Metrics], *, method: PerKmMethod = "total") -> dict[str, float]:
    """Mean DS, RC, IP over routes and infractions per km per kind (the paper's Table I figures).

    Keys: driving_score, route_completion, infraction_penalty (means, DS/RC in percent),
    routes, km_driven, and one per infraction kind (per km).
    """
    routes = list(metrics_list)
    n = len(routes)
    out: dict[str, float] = {
        "driving_score": sum(m.driving_score for m in routes) / n if n else 0.0,
        "route_completion": sum(m.route_completion for m in routes) / n if n else 0.0,
        "infraction_penalty": sum(m.infraction_penalty for m in routes) / n if n else 0.0,
        "routes": float(n),
        "km_driven": sum(km_driven(m) for m in routes),
    }
    out.update(infractions_per_km(routes, method=method))
    return out


def _status(m: Metrics) -> str:
    if m.end == "completed":
        return "Completed"
    reason = _FAILURES.get(m.end)
    return f"Failed - {reason}" if reason else "Failed"


def route_record(m: Metrics, index: int, route_id: str | None = None) -> dict:
    """One ``_checkpoint.records`` entry (RouteRecord.__dict__ of the Leaderboard)."""
    infractions: dict[str, list[str]] = {key: [] for key in LEADERBOARD_KEYS.values()}
    for inf in m.infractions:
        infractions[LEADERBOARD_KEYS[inf.kind]].append(inf.detail or inf.kind)
    return {
        "route_id": route_id if route_id is not None else f"RouteScenario_{index}",
        "index": index,
        "status": _status(m),
        "infractions": infractions,
        "scores": {
            "score_route": m.route_completion,
            "score_penalty": m.infraction_penalty,
            "score_composed": m.driving_score,
        },
        "meta": {"duration_system": m.wall_time, "duration_game": m.sim_time, "route_length": m.route_length},
    }


def results_json(
    metrics_list: Sequence[Metrics],
    *,
    route_ids: Sequence[str] | None = None,
    sensors: Sequence[str] = (),
    method: PerKmMethod = "leaderboard",
) -> dict:
    """The Leaderboard 1.0 results file (``--checkpoint`` JSON) for these routes.

    Per-km values follow the released Leaderboard code unless ``method="total"``;
    ``scores_std_dev`` uses n - 1 and is "NaN" for a single route, as the Leaderboard does.
    """
    records = [route_record(m, i, route_ids[i] if route_ids else None) for i, m in enumerate(metrics_list)]
    n = len(records)
    means = {
        key: (sum(r["scores"][key] for r in records) / n if n else 0.0)
        for key in ("score_route", "score_penalty", "score_composed")
    }
    if n > 1:
        std: dict[str, float | str] = {
            key: math.sqrt(sum((r["scores"][key] - means[key]) ** 2 for r in records) / (n - 1)) for key in means
        }
    else:
        std = dict.fromkeys(means, "NaN")
    per_km = infractions_per_km(metrics_list, method=method)
    global_infractions = {LEADERBOARD_KEYS[kind]: rate for kind, rate in per_km.items()}
    failed = [(r["route_id"], r["index"], r["status"]) for r in records if r["status"] != "Completed"]
    global_record = {
        "route_id": -1,
        "index": -1,
        "status": "Failed" if failed else "Completed",
        "infractions": global_infractions,
        "scores": means,
        "scores_std_dev": std,
        "meta": {"exceptions": failed} if failed else {},
    }
    flat = {**means, **global_infractions}
    agent_errors = any("Agent" in r["status"] for r in records)
    return {
        "_checkpoint": {"global_record": global_record, "progress": [n, n], "records": records},
        "entry_status": "Finished with agent errors" if agent_errors else "Finished",
        "eligible": True,
        "labels": [label for _, label in RESULT_LABELS],
        "sensors": list(sensors),
        "values": [f"{flat[key]:.3f}" for key, _ in RESULT_LABELS],
    }


def _mean_spread(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for fewer than two values)."""
    mean = sum(values) / len(values)
    return mean, (statistics.stdev(values) if len(values) > 1 else 0.0)


def table_rows(metrics_list: Iterable[Metrics], *, method: PerKmMethod = "total") -> list[dict]:
    """Per scenario (plus "all"): each Table I column as (mean, spread) over seeds.

    Within a seed the routes are aggregated (:func:`aggregate`); the spread is the sample
    standard deviation of those per-seed figures.
    """
    routes = list(metrics_list)
    groups: dict[str, list[Metrics]] = {}
    for m in routes:
        groups.setdefault(m.scenario, []).append(m)
    if len(groups) > 1:
        groups["all"] = routes
    rows = []
    for name, members in groups.items():
        seeds: dict[int, list[Metrics]] = {}
        for m in members:
            seeds.setdefault(m.seed, []).append(m)
        per_seed = [aggregate(ms, method=method) for _, ms in sorted(seeds.items())]
        row: dict = {"scenario": name, "seeds": len(per_seed), "routes": len(members)}
        for _, key in TABLE_COLUMNS:
            row[key] = _mean_spread([a[key] for a in per_seed])
        rows.append(row)
    return rows


def format_table(metrics_list: Iterable[Metrics], *, method: PerKmMethod = "total") -> str:
    """Table I as text: scenario, seeds, then DS, RC, IP and the per-km columns as mean ± spread."""
    rows = table_rows(metrics_list, method=method)
    headers = ["Scenario", "Seeds", *(h for h, _ in TABLE_COLUMNS)]
    body = []
    for row in rows:
        cells = [row["scenario"], str(row["seeds"])]
        for _, key in TABLE_COLUMNS:
            mean, spread = row[key]
            digits = 1 if key in ("driving_score", "route_completion") else 2
            cells.append(f"{mean:.{digits}f} ± {spread:.{digits}f}")
        body.append(cells)
    widths = [max(len(r[i]) for r in [headers, *body]) for i in range(len(headers))]
    lines = [
        "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))
        for r in [headers, *body]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def print_table(metrics_list: Iterable[Metrics], *, method: PerKmMethod = "total") -> None:
    """Print :func:`format_table`."""
    print(format_table(metrics_list, method=method))
