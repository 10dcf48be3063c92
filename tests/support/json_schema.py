"""Validate a decoded wire message against the JSON Schema generated from schemas/ (its JSON form)."""

from __future__ import annotations

import base64
import json
from typing import Any

import jsonschema

from schemas import jsonschema_export


def json_form(obj: Any) -> Any:
    """A plain-msgpack-decoded message in its JSON form: bin -> the base64 string the schema describes."""
    if isinstance(obj, bytes):
        return base64.b64encode(obj).decode()
    if isinstance(obj, dict):
        return {k: json_form(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [json_form(v) for v in obj]
    return obj


def validate_wire(name: str, wire: Any) -> None:
    """Raise jsonschema.ValidationError unless `wire` (msgpack-decoded) fits schemas/jsonschema/<name>.json."""
    schema = json.loads((jsonschema_export.OUT_DIR / f"{name}.json").read_text())
    jsonschema.Draft202012Validator(schema).validate(json_form(wire))
