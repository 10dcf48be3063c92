"""Raw Zenoh queries for contract tests: plain zenoh in, plain msgpack out (no project decoding)."""

from __future__ import annotations

import dataclasses
import threading
from typing import Any

import msgpack
import zenoh

from schemas import keys


@dataclasses.dataclass
class Replies:
    """Everything one query got back: ok payloads and error-reply texts, unconsolidated."""

    ok: list[bytes]
    errors: list[str]

    @property
    def count(self) -> int:
        return len(self.ok) + len(self.errors)

    def only(self) -> dict[str, Any]:
        """The single ok reply decoded by plain msgpack; fails unless exactly one reply came back."""
        assert self.count == 1, f"expected exactly 1 reply, got {len(self.ok)} ok + errors {self.errors}"
        assert self.ok, f"expected an ok reply, got error replies {self.errors}"
        reply = msgpack.unpackb(self.ok[0], raw=False, strict_map_key=True)
        assert isinstance(reply, dict), f"reply is not a msgpack map: {reply!r}"
        return reply


def ask(session: zenoh.Session, payload: bytes, *, key: str = keys.PLANNER_PLAN, timeout: float = 5.0) -> Replies:
    """One query with no consolidation, so duplicate replies would show."""
    ok, errors = [], []
    for reply in session.get(key, payload=payload, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE):
        if reply.ok is not None:
            ok.append(reply.ok.payload.to_bytes())
        else:
            errors.append(reply.err.payload.to_string())
    return Replies(ok, errors)


def pack(value: Any) -> bytes:
    """msgpack bytes by the plain msgpack package (floats as float64, NaN/inf allowed)."""
    return msgpack.packb(value, use_bin_type=True)


class GatedHandler:
    """A queryable handler that blocks until `release` is set: `started` once a call is running, `calls` the
    payloads in the order the handler saw them; it answers b"done:" + payload (for queueing tests)."""

    def __init__(self) -> None:
        self.started, self.release = threading.Event(), threading.Event()
        self.calls: list[bytes] = []

    def __call__(self, payload: bytes) -> bytes:
        self.calls.append(payload)
        self.started.set()
        self.release.wait(10)
        return b"done:" + payload
