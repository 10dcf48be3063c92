"""Every abnormal request gets a well-formed `error` reply naming the field (core level, no bus)."""

from __future__ import annotations

import math

import msgpack
import msgspec
import pytest

from schemas.common import ERROR_CODES
from schemas.planner import MAX_MESSAGE_BYTES
from services.planner.core.api import handle_plan_bytes
from services.planner.scenarios import straight_request


def valid() -> dict:
    return msgpack.unpackb(msgspec.msgpack.encode(straight_request(v=8.0)), raw=False)


def ask(obj) -> dict:
    payload = obj if isinstance(obj, bytes) else msgpack.packb(obj, use_bin_type=True)
    return msgpack.unpackb(handle_plan_bytes(payload), raw=False)


def mutate(fn):
    req = valid()
    fn(req)
    return req


def _obstacles(bad=None) -> list[dict]:
    """Three pedestrians ahead with two hypotheses each; `bad` spoils one field in place."""
    obs = [
        {
            "id": i,
            "kind": "pedestrian",
            "x": 30.0 + 5 * i,
            "y": 6.0,
            "yaw": -1.57,
            "v": 1.2,
            "length": 0.5,
            "width": 0.5,
            "predictions": [
                {
                    "probability": 0.5,
                    "dt": 0.2,
                    "x": [30.0 + 5 * i] * 8,
                    "y": [6.0 - 0.24 * k for k in range(8)],
                    "yaw": [-1.57] * 8,
                }
                for _ in range(2)
            ],
        }
        for i in range(3)
    ]
    if bad is not None:
        bad(obs)
    return obs


CASES = {
    "undecodable": (b"\xc1\xff\x00", "malformed", None),
    "not_a_map": (msgpack.packb([1, 2, 3]), "malformed", None),
    "empty_payload": (b"", "malformed", None),
    "wrong_version": (mutate(lambda r: r.update(version=2)), "unsupported_version", "version"),
    "missing_version": (mutate(lambda r: r.pop("version")), "unsupported_version", "version"),
    "missing_ego": (mutate(lambda r: r.pop("ego")), "invalid_field", "ego"),
    "missing_ego_x": (mutate(lambda r: r["ego"].pop("x")), "invalid_field", "x"),
    "mistyped_speed": (mutate(lambda r: r["ego"].update(v="fast")), "invalid_field", "ego.v"),
    "bad_kind": (mutate(lambda r: r.update(stops=[{"x": 1.0, "y": 0.0, "kind": "purple"}])), "invalid_field", "kind"),
    "nan_x": (mutate(lambda r: r["ego"].update(x=math.nan)), "invalid_value", "ego.x"),
    "inf_path": (
        mutate(lambda r: r["reference_path"]["x"].__setitem__(3, math.inf)),
        "invalid_value",
        "reference_path",
    ),
    "negative_speed": (mutate(lambda r: r["ego"].update(v=-1.0)), "invalid_value", "ego.v"),
    "style_high": (mutate(lambda r: r.update(style=1.5)), "invalid_value", "style"),
    "style_low": (mutate(lambda r: r.update(style=-0.1)), "invalid_value", "style"),
    "empty_path": (
        mutate(lambda r: r.update(reference_path={"x": [], "y": []})),
        "invalid_reference_path",
        "reference_path",
    ),
    "one_point": (
        mutate(lambda r: r.update(reference_path={"x": [0.0], "y": [0.0]})),
        "invalid_reference_path",
        "reference_path",
    ),
    "duplicate_points": (
        mutate(lambda r: r.update(reference_path={"x": [0.0, 1.0, 1.0, 2.0], "y": [0.0] * 4})),
        "invalid_reference_path",
        "reference_path",
    ),
    "ragged_path": (mutate(lambda r: r["reference_path"]["y"].pop()), "invalid_reference_path", "reference_path"),
    "road_left_negative": (mutate(lambda r: r["road"].update(left=-1.0)), "invalid_value", "road.left"),
    "road_array_wrong_length": (mutate(lambda r: r["road"].update(left=[3.0, 3.0])), "invalid_value", "road.left"),
    "bad_probability": (
        mutate(
            lambda r: r.update(
                obstacles=[
                    {
                        "id": 1,
                        "kind": "vehicle",
                        "x": 20.0,
                        "y": 0.0,
                        "yaw": 0.0,
                        "predictions": [{"probability": 2.0, "dt": 0.1, "x": [20.0], "y": [0.0], "yaw": [0.0]}],
                    }
                ]
            )
        ),
        "invalid_value",
        "probability",
    ),
    "nan_in_second_obstacles_prediction": (
        mutate(
            lambda r: r.update(
                obstacles=_obstacles(bad=lambda obs: obs[1]["predictions"][1]["y"].__setitem__(4, math.nan))
            )
        ),
        "invalid_value",
        "obstacles[1].predictions[1].y[4]",
    ),
    "ragged_prediction": (
        mutate(lambda r: r.update(obstacles=_obstacles(bad=lambda obs: obs[2]["predictions"][0]["yaw"].pop()))),
        "invalid_value",
        "obstacles[2].predictions[0]",
    ),
    "zero_width_obstacle": (
        mutate(lambda r: r.update(obstacles=_obstacles(bad=lambda obs: obs[2].update(width=0.0)))),
        "invalid_value",
        "obstacles[2].width",
    ),
    "zero_dt": (mutate(lambda r: r["options"].update(dt=0.0)), "invalid_value", "options.dt"),
    "empty_offsets": (mutate(lambda r: r["options"].update(lateral_offsets=[])), "invalid_value", "lateral_offsets"),
    "too_many_points": (
        mutate(
            lambda r: r.update(
                reference_path={"x": [float(i) for i in range(10_001)], "y": [0.0] * 10_001},
                road={"left": 2.0, "right": -2.0},
            )
        ),
        "too_large",
        "reference_path",
    ),
    "too_many_obstacles": (
        mutate(
            lambda r: r.update(
                obstacles=[{"id": i, "kind": "static", "x": 50.0 + i, "y": 9.0, "yaw": 0.0} for i in range(513)]
            )
        ),
        "too_large",
        "obstacles",
    ),
    "too_many_hypotheses": (
        mutate(
            lambda r: r.update(
                obstacles=[
                    {
                        "id": 1,
                        "kind": "vehicle",
                        "x": 20.0,
                        "y": 0.0,
                        "yaw": 0.0,
                        "predictions": [{"probability": 0.1, "dt": 0.1, "x": [20.0], "y": [0.0], "yaw": [0.0]}] * 9,
                    }
                ]
            )
        ),
        "too_large",
        "predictions",
    ),
    "over_4_mb": (
        b"\x80" * 0 + msgpack.packb({"version": 1, "blob": b"x" * (MAX_MESSAGE_BYTES + 1)}),
        "too_large",
        None,
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_gets_structured_error(case):
    payload, code, field = CASES[case]
    reply = ask(payload)
    assert reply["status"] == "error", reply
    assert reply["error"]["code"] == code, reply["error"]
    assert reply["error"]["code"] in ERROR_CODES
    assert reply["trajectory"] is None
    if field is not None:
        assert field in reply["error"]["message"], reply["error"]["message"]
    if isinstance(payload, dict) and "request_id" in payload:
        assert reply["request_id"] == payload["request_id"], "the request id is echoed even on errors"


def test_valid_request_after_errors_still_planned():
    for payload, _, _ in CASES.values():
        ask(payload)
    reply = ask(valid())
    assert reply["status"] == "ok" and reply["trajectory"]["t"][0] == 0.0


def test_extra_fields_are_ignored_and_ints_accepted_for_floats():
    req = valid()
    req["future_field"] = {"anything": [1, 2]}
    req["ego"]["v"] = 8  # an integer where a float is expected
    reply = ask(req)
    assert reply["status"] == "ok"


def test_reply_shape_and_trajectory_grid():
    req = valid()
    req["options"].update(dt=0.2, horizon=4.0, horizons=[3.0, 4.0], return_candidates=True)
    reply = ask(req)
    tr = reply["trajectory"]
    assert len(tr["t"]) == 21 and tr["t"][0] == 0.0
    steps = [b - a for a, b in zip(tr["t"], tr["t"][1:], strict=False)]
    assert max(steps) - min(steps) < 1e-9 and abs(steps[0] - 0.2) < 1e-9
    assert all(len(tr[k]) == 21 for k in ("x", "y", "yaw", "v", "a", "kappa"))
    assert reply["stats"]["candidates"] == len(reply["candidates"]) == sum(reply["stats"]["per_mode"].values())
    assert reply["stats"]["compute_ms"] > 0.0
    assert {c["mode"] for c in reply["candidates"]} <= {"velocity_keeping", "following", "stopping", "merging"}
    feasible = [c for c in reply["candidates"] if c["feasible"]]
    assert len(feasible) == reply["stats"]["collision_free"]
    assert all(c["reason"] for c in reply["candidates"] if not c["feasible"])
    assert reply["cost"]["total"] == pytest.approx(min(c["cost"] for c in feasible))


def test_valid_obstacles_pass_and_huge_finite_values_are_not_mistaken_for_inf():
    """The vectorised obstacle check sums each sample list: an overflowing sum of finite values must not reject."""
    from services.planner.core.validation import decode_request

    ok = mutate(lambda r: r.update(obstacles=_obstacles()))
    assert ask(ok)["status"] == "ok"
    huge = mutate(
        lambda r: r.update(obstacles=_obstacles(bad=lambda obs: obs[0]["predictions"][0].update(x=[1e308] * 8)))
    )
    req = decode_request(msgpack.packb(huge, use_bin_type=True))  # no RequestError
    assert req.obstacles[0].predictions[0].x[0] == 1e308
