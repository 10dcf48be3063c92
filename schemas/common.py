"""Pieces shared by every message: schema version, status, structured errors.

Every message on the bus is a msgpack map with string keys, produced from the
msgspec Structs in this package; any msgpack library can decode it.
"""

from __future__ import annotations

from typing import Literal

import msgspec

SCHEMA_VERSION = 1
"""Version of the wire contract; every message carries it as `version`."""

Status = Literal["ok", "fallback", "error"]
"""`ok`: normal answer; `fallback`: a degraded but safe answer; `error`: no answer, see `error`."""

ErrorCode = Literal[
    "malformed",  # payload is not a msgpack map
    "unsupported_version",  # `version` is missing or not one this service speaks
    "invalid_field",  # a field is missing, of the wrong type or an unknown enum value
    "invalid_value",  # NaN/inf, out of range, inconsistent lengths
    "invalid_reference_path",  # empty, one-point, duplicate-point or ragged reference path
    "too_large",  # message or one of its arrays over the documented limits
    "internal_error",  # the service failed; the message says how
]
ERROR_CODES: tuple[str, ...] = ErrorCode.__args__  # type: ignore[attr-defined]


class Struct(msgspec.Struct, kw_only=True, omit_defaults=False):
    """Base of every wire struct: keyword-only, string-keyed map on the wire, unknown keys ignored."""


class ErrorInfo(Struct, kw_only=True):
    """Structured error: a machine-readable `code` and a message naming the offending field."""

    code: ErrorCode
    message: str
