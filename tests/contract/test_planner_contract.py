"""The planner's wire contract through a real router and a real `paas planner` process.

Every query gets exactly one reply, decoded here by the plain `msgpack` package:
a valid request gets a trajectory; every kind of bad input gets status "error"
with a documented error code and a message naming the field, and the replica keeps
answering afterwards.
"""

from __future__ import annotations

import copy
import math

import hypothesis.strategies as st
import msgpack
import pytest
from hypothesis import HealthCheck, given, settings

from schemas.common import ERROR_CODES, SCHEMA_VERSION
from schemas.planner import MAX_MESSAGE_BYTES, MAX_OBSTACLES, MAX_PATH_POINTS, MODES
from tests.contract.conftest import PLANNER_INSTANCE
from tests.support.plan_requests import valid_request, with_nested, with_path, without
from tests.support.wire import ask, pack

pytestmark = pytest.mark.contract

NAN, INF = float("nan"), float("inf")
XS = [float(i) for i in range(100)]
ZEROS = [0.0] * 100


def _obstacle(i: int) -> dict:
    return {"id": i, "kind": "static", "x": 200.0 + i, "y": 50.0, "yaw": 0.0}


def _oversize_payload() -> bytes:
    """A valid request padded with an (ignored) extra field to just over the message limit."""
    return pack(valid_request("oversize", padding="x" * (MAX_MESSAGE_BYTES + 1024)))


def _duplicate_point_path() -> dict:
    xs = list(XS)
    xs[10] = xs[9]
    return with_path(valid_request(), xs, ZEROS)


# (id, payload, expected error code, any of these must appear in error.message)
ABNORMAL = [
    ("undecodable", b"\xc1\xc1\xc1 not msgpack", "malformed", ("payload", "msgpack")),
    ("empty_payload", b"", "malformed", ("payload", "msgpack")),
    ("not_a_map_list", pack([1, 2, 3]), "malformed", ("payload", "map")),
    ("not_a_map_scalar", pack(42), "malformed", ("payload", "map")),
    ("wrong_version", pack(valid_request(version=SCHEMA_VERSION + 98)), "unsupported_version", ("version",)),
    ("missing_version", pack(without(valid_request(), "version")), "unsupported_version", ("version",)),
    ("mistyped_version", pack(valid_request(version="one")), "unsupported_version", ("version",)),
    ("missing_ego", pack(without(valid_request(), "ego")), "invalid_field", ("ego",)),
    ("missing_road", pack(without(valid_request(), "road")), "invalid_field", ("road",)),
    (
        "missing_ego_x",
        pack(with_nested(valid_request(), "ego", {"y": 0.0, "yaw": 0.0, "v": 8.0})),
        "invalid_field",
        ("ego.x", "`x`"),
    ),
    ("mistyped_desired_speed", pack(valid_request(desired_speed="fast")), "invalid_field", ("desired_speed",)),
    ("mistyped_ego_x", pack(with_nested(valid_request(), "ego.x", "five")), "invalid_field", ("ego.x",)),
    ("mistyped_obstacles", pack(valid_request(obstacles={"a": 1})), "invalid_field", ("obstacles",)),
    (
        "unknown_obstacle_kind",
        pack(valid_request(obstacles=[dict(_obstacle(0), kind="ufo")])),
        "invalid_field",
        ("kind",),
    ),
    ("nan_ego_v", pack(with_nested(valid_request(), "ego.v", NAN)), "invalid_value", ("ego.v",)),
    ("inf_desired_speed", pack(valid_request(desired_speed=INF)), "invalid_value", ("desired_speed",)),
    ("neg_inf_ego_x", pack(with_nested(valid_request(), "ego.x", -INF)), "invalid_value", ("ego.x",)),
    (
        "nan_in_reference_path",
        pack(with_path(valid_request(), XS, [*ZEROS[:3], NAN, *ZEROS[4:]])),
        "invalid_value",
        ("reference_path",),
    ),
    ("style_above_1", pack(valid_request(style=1.5)), "invalid_value", ("style",)),
    ("style_below_0", pack(valid_request(style=-0.1)), "invalid_value", ("style",)),
    ("empty_reference_path", pack(with_path(valid_request(), [], [])), "invalid_reference_path", ("reference_path",)),
    (
        "one_point_reference_path",
        pack(with_path(valid_request(), [0.0], [0.0])),
        "invalid_reference_path",
        ("reference_path",),
    ),
    ("duplicate_point_reference_path", pack(_duplicate_point_path()), "invalid_reference_path", ("reference_path",)),
    (
        "ragged_reference_path",
        pack(with_path(valid_request(), XS, ZEROS[:-1])),
        "invalid_reference_path",
        ("reference_path",),
    ),
    (
        "too_many_path_points",
        pack(with_path(valid_request(), [float(i) for i in range(MAX_PATH_POINTS + 1)], [0.0] * (MAX_PATH_POINTS + 1))),
        "too_large",
        ("reference_path",),
    ),
    (
        "too_many_obstacles",
        pack(valid_request(obstacles=[_obstacle(i) for i in range(MAX_OBSTACLES + 1)])),
        "too_large",
        ("obstacles",),
    ),
    ("payload_over_4MB", _oversize_payload(), "too_large", ("message", "payload", "bytes")),
]


def _assert_good_trajectory(reply: dict) -> None:
    assert reply["status"] in ("ok", "fallback"), reply.get("error")
    assert reply["error"] is None
    assert reply["mode"] in MODES
    traj = reply["trajectory"]
    n = len(traj["t"])
    assert n >= 2
    for field in ("x", "y", "yaw", "v", "a", "kappa"):
        assert len(traj[field]) == n, field
        assert all(math.isfinite(v) for v in traj[field]), field
    assert traj["t"][0] == 0.0
    steps = [b - a for a, b in zip(traj["t"], traj["t"][1:], strict=False)]
    assert max(steps) - min(steps) < 1e-6 and min(steps) > 0, "t must be uniformly spaced"


def test_valid_request_gets_a_trajectory(router, planner):
    reply = ask(router.session, pack(valid_request("valid-1"))).only()
    _assert_good_trajectory(reply)
    assert reply["version"] == SCHEMA_VERSION
    assert reply["request_id"] == "valid-1"
    assert reply["served_by"] == PLANNER_INSTANCE
    traj = reply["trajectory"]
    assert abs(traj["x"][0] - 5.0) < 0.5 and abs(traj["y"][0]) < 0.5, "starts at the ego"
    assert traj["x"][-1] > traj["x"][0], "drives forward along the path"


def test_valid_requests_in_a_row_each_get_exactly_one_reply(router, planner):
    for i in range(20):
        reply = ask(router.session, pack(valid_request(f"row-{i}"))).only()
        assert reply["request_id"] == f"row-{i}"
        assert reply["status"] in ("ok", "fallback")


@pytest.mark.parametrize(("payload", "code", "names"), [c[1:] for c in ABNORMAL], ids=[c[0] for c in ABNORMAL])
def test_abnormal_input_gets_one_structured_error_then_service_recovers(router, planner, payload, code, names):
    assert code in ERROR_CODES
    reply = ask(router.session, payload).only()
    assert reply["status"] == "error"
    assert reply["version"] == SCHEMA_VERSION
    assert reply["served_by"] == PLANNER_INSTANCE
    error = reply["error"]
    assert isinstance(error, dict), reply
    assert error["code"] in ERROR_CODES
    assert error["code"] == code, error
    assert any(name in error["message"] for name in names), f"message must name one of {names}: {error}"
    assert reply["trajectory"] is None

    after = ask(router.session, pack(valid_request("after-abnormal"))).only()
    _assert_good_trajectory(after)
    assert after["request_id"] == "after-abnormal"


def test_error_reply_echoes_request_id_and_stamp(router, planner):
    reply = ask(router.session, pack(valid_request("bad-style", stamp=12.5, style=7.0))).only()
    assert reply["status"] == "error"
    assert reply["request_id"] == "bad-style"
    assert reply["stamp"] == 12.5


def test_extra_fields_are_ignored(router, planner):
    request = valid_request("extra", future_field={"nested": [1, 2]})
    request["ego"] = dict(request["ego"], colour="red")
    _assert_good_trajectory(ask(router.session, pack(request)).only())


_SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@_SETTINGS
@given(payload=st.binary(max_size=256))
def test_any_bytes_get_exactly_one_reply(router, planner, payload):
    reply = ask(router.session, payload).only()
    assert reply["status"] == "error"
    assert reply["error"]["code"] in ERROR_CODES


_scalars = st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=8)
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12,
)
_FIELDS = ["version", "request_id", "stamp", "ego", "reference_path", "road", "desired_speed", "obstacles", "style"]


@_SETTINGS
@given(changes=st.dictionaries(st.sampled_from(_FIELDS), _values, max_size=3))
def test_mutated_requests_get_exactly_one_wellformed_reply(router, planner, changes):
    request = copy.deepcopy(valid_request("mutant"))
    request.update(changes)
    reply = ask(router.session, msgpack.packb(request)).only()
    assert reply["status"] in ("ok", "fallback", "error")
    if reply["status"] == "error":
        assert reply["error"]["code"] in ERROR_CODES
        assert reply["error"]["message"]
    else:
        _assert_good_trajectory(reply)
