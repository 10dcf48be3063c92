"""The wire contract: generated JSON Schema files, string-keyed msgpack maps, one key registry."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import jsonschema
import msgpack
import msgspec
import pytest

from schemas import jsonschema_export, keys
from schemas.common import ERROR_CODES
from schemas.planner import PlanReply
from services.planner.core.api import handle_plan_bytes
from services.planner.scenarios import standard_request, straight_request

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", sorted(jsonschema_export.MESSAGES))
def test_committed_json_schema_matches_definitions(name):
    path = jsonschema_export.OUT_DIR / f"{name}.json"
    assert path.exists(), f"run `python -m schemas.jsonschema_export` to create {path.name}"
    assert path.read_text() == jsonschema_export.render(name, jsonschema_export.MESSAGES[name]), (
        f"{path.name} drifted from schemas/: run `python -m schemas.jsonschema_export`"
    )


def _validator(name):
    schema = json.loads((jsonschema_export.OUT_DIR / f"{name}.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_requests_and_replies_validate_against_the_json_schema():
    req_v, rep_v = _validator("plan_request"), _validator("plan_reply")
    for req in (standard_request(10), straight_request(v=0.0, stops=[(40.0, 0.0, "red_light")])):
        wire = msgpack.unpackb(msgspec.msgpack.encode(req), raw=False)
        req_v.validate(wire)
        reply = msgpack.unpackb(handle_plan_bytes(msgspec.msgpack.encode(req)), raw=False)
        rep_v.validate(reply)
        assert reply["status"] in ("ok", "fallback")
    err = msgpack.unpackb(handle_plan_bytes(b"\xc1"), raw=False)
    rep_v.validate(err)
    assert err["status"] == "error" and err["error"]["code"] in ERROR_CODES


def test_schema_rejects_a_request_missing_required_fields():
    req_v = _validator("plan_request")
    wire = msgpack.unpackb(msgspec.msgpack.encode(standard_request(0)), raw=False)
    del wire["reference_path"]
    with pytest.raises(jsonschema.ValidationError):
        req_v.validate(wire)


def test_wire_maps_have_string_keys_and_a_version():
    wire = msgpack.unpackb(msgspec.msgpack.encode(PlanReply()), raw=False, strict_map_key=True)

    def walk(obj):
        if isinstance(obj, dict):
            assert all(isinstance(k, str) for k in obj)
            for v in obj.values():
                walk(v)
        elif isinstance(obj, list):
            for v in obj:
                walk(v)

    walk(wire)
    assert wire["version"] == 1


def test_key_registry_builds_valid_keys():
    assert keys.alive("planner", "host-1") == keys.ALIVE_PREFIX + "/planner/host-1"
    assert keys.session("s1", "clock").startswith(keys.SESSION_PREFIX + "/s1/")
    for bad in ("a/b", "*", "", "x$"):
        with pytest.raises(ValueError):
            keys.alive("planner", bad)
    assert not keys.PLANNER_PLAN.startswith(keys.SESSION_PREFIX), "sessions cannot collide with the planner"


def _string_literals(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            yield node.lineno, node.value


def test_no_key_literal_outside_the_registry():
    allowed = {REPO / "schemas" / "keys.py", REPO / "examples" / "plan_client.py"}
    offenders = []
    for folder in ("paas", "services", "schemas", "tests", "examples"):
        for path in (REPO / folder).rglob("*.py"):
            if path in allowed:
                continue
            for line, text in _string_literals(path):
                if text.startswith(keys.ROOT + "/"):
                    offenders.append(f"{path.relative_to(REPO)}:{line}: {text!r}")
    assert not offenders, "key expressions must come from schemas/keys.py:\n" + "\n".join(offenders)
