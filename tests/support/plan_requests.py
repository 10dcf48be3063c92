"""Plain-dict PlanRequests (wire layout) for tests: one valid scene and helpers to break it."""

from __future__ import annotations

import copy
from typing import Any

from schemas.common import SCHEMA_VERSION


def valid_request(request_id: str = "test-1", **changes: Any) -> dict[str, Any]:
    """Straight 100 m reference path along y = 0, 7 m road, ego at x = 5 m doing 8 m/s."""
    xs = [float(i) for i in range(100)]
    request: dict[str, Any] = {
        "version": SCHEMA_VERSION,
        "request_id": request_id,
        "stamp": 0.0,
        "ego": {"x": 5.0, "y": 0.0, "yaw": 0.0, "v": 8.0},
        "reference_path": {"x": xs, "y": [0.0] * len(xs)},
        "road": {"left": 3.5, "right": -3.5},
        "desired_speed": 10.0,
    }
    request.update(changes)
    return request


def light_request(request_id: str = "light-1") -> dict[str, Any]:
    """A valid request with a small sampling grid, for load tests where planning time is not the point."""
    return valid_request(
        request_id,
        options={"horizons": [4.0, 5.0], "lateral_offsets": [-1.0, 0.0, 1.0], "speed_offsets": [-1.38, 0.0, 1.38]},
    )


def with_path(request: dict[str, Any], xs: list[float], ys: list[float]) -> dict[str, Any]:
    out = copy.deepcopy(request)
    out["reference_path"] = {"x": xs, "y": ys}
    return out


def without(request: dict[str, Any], field: str) -> dict[str, Any]:
    out = copy.deepcopy(request)
    del out[field]
    return out


def with_nested(request: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """Copy with `a.b.c` set to `value`."""
    out = copy.deepcopy(request)
    *parents, leaf = path.split(".")
    node = out
    for part in parents:
        node = node[part]
    node[leaf] = value
    return out
