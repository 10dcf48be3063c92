"""Bytes in, bytes out: decode and validate a PlanRequest, plan, encode the PlanReply.

This is the whole planner service minus the bus; the Zenoh adapter only moves bytes. It never
raises: bad input and internal failures both become a reply with status `error`.
"""

from __future__ import annotations

import logging
import time

import msgspec

from schemas.common import ErrorInfo
from schemas.planner import PlanReply, PlanStats
from services.planner.core.planner import Planner
from services.planner.core.validation import RequestError, decode_request, probe

log = logging.getLogger(__name__)
_encoder = msgspec.msgpack.Encoder()


def error_reply(
    code: str,
    message: str,
    request_id: str = "",
    stamp: float = 0.0,
    served_by: str = "",
    compute_ms: float = 0.0,
) -> PlanReply:
    """A well-formed reply with status `error`."""
    return PlanReply(
        request_id=request_id,
        stamp=stamp,
        status="error",
        error=ErrorInfo(code=code, message=message),
        stats=PlanStats(compute_ms=compute_ms),
        served_by=served_by,
    )


def handle_plan_bytes(payload: bytes, planner: Planner | None = None, served_by: str = "") -> bytes:
    """Answer one request payload; always returns an encoded PlanReply, never raises."""
    received = time.perf_counter()
    planner = planner or _default_planner()
    try:
        req = decode_request(bytes(payload))
        reply = planner.plan(req, received=received)
    except RequestError as e:
        rid, stamp = probe(bytes(payload))
        reply = error_reply(e.code, e.message, rid, stamp, compute_ms=(time.perf_counter() - received) * 1e3)
    except Exception as e:  # the service must answer whatever happens
        log.exception("planner failed")
        rid, stamp = probe(bytes(payload))
        reply = error_reply("internal_error", f"{type(e).__name__}: {e}", rid, stamp)
    reply.served_by = served_by
    return _encoder.encode(reply)


_PLANNER: Planner | None = None


def _default_planner() -> Planner:
    global _PLANNER
    if _PLANNER is None:
        _PLANNER = Planner()
    return _PLANNER
