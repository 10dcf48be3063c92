"""What `paas replay` does to a recording, without Zenoh: pick, re-key, time and compare messages.

* `load`: the recorded (key, payload, log time) in log-time order, filtered by a key predicate.
* `retarget`: a key and payload moved to another session id. Keys are rebuilt with
  `schemas.keys.session(new, *rest)`; payloads whose top-level `session` field names the old id get
  the new one (plain msgpack round trip, every other field untouched), so a replay never looks like
  the live session it came from.
* `schedule`: the wall-clock offset of each message, (log_time - first log_time) / rate; `--fast`
  is rate = inf (all offsets 0: as fast as the bus takes them, with CongestionControl.BLOCK).
* `compare_replies`: how a new PlanReply differs from the recorded one (status, mode, the chosen
  trajectory's max position / speed difference over the common samples, sample counts, total cost),
  the regression check of `paas replay --replan`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable
from pathlib import Path

import msgpack
import numpy as np

from schemas import keys
from schemas.planner import PlanReply
from services.recorder.core import read_messages, session_id_of


@dataclasses.dataclass(frozen=True)
class Recorded:
    key: str
    payload: bytes
    log_time_ns: int


def load(path: str | Path, select: Callable[[str], bool] | None = None) -> list[Recorded]:
    """Messages of a recording (also a crash-truncated one) in log-time order (stable)."""
    rows = [
        Recorded(channel.topic, bytes(message.data), message.log_time)
        for _schema, channel, message in read_messages(path)
        if select is None or select(channel.topic)
    ]
    rows.sort(key=lambda r: r.log_time_ns)
    return rows


def retarget_key(key: str, new_session: str) -> str:
    """`key` of session S moved to `new_session` (keys outside a session are returned unchanged)."""
    sid = session_id_of(key)
    if sid is None:
        return key
    rest = key[len(keys.session(sid)) + 1 :]
    return keys.session(new_session, *rest.split("/")) if rest else keys.session(new_session)


def retarget_payload(payload: bytes, old_session: str, new_session: str) -> bytes:
    """The payload with a top-level `session` equal to `old_session` set to `new_session`."""
    try:
        doc = msgpack.unpackb(payload, raw=False, strict_map_key=False)
    except (ValueError, msgpack.UnpackException):
        return payload
    if isinstance(doc, dict) and doc.get("session") == old_session:
        doc["session"] = new_session
        return msgpack.packb(doc, use_bin_type=True)
    return payload


def retarget(message: Recorded, new_session: str | None) -> Recorded:
    if new_session is None:
        return message
    old = session_id_of(message.key)
    if old is None:
        return message
    return Recorded(
        retarget_key(message.key, new_session),
        retarget_payload(message.payload, old, new_session),
        message.log_time_ns,
    )


def schedule(messages: Iterable[Recorded], rate: float) -> np.ndarray:
    """Seconds after the start at which each message is due: (log time - first) / rate; zeros when rate = inf."""
    t = np.array([m.log_time_ns for m in messages], dtype=np.int64)
    if not len(t) or math.isinf(rate):
        return np.zeros(len(t))
    if rate <= 0:
        raise ValueError("rate must be positive")
    return (t - t[0]).astype(float) / 1e9 / rate


@dataclasses.dataclass(frozen=True)
class ReplyDiff:
    """How a re-planned reply differs from the recorded one."""

    request_id: str
    status_changed: bool
    mode_changed: bool
    samples_changed: bool
    max_position_m: float
    """max distance between chosen-trajectory samples of the same index, m (NaN without two trajectories)"""
    max_speed_ms: float
    """max |v_new - v_old| over the same samples, m/s"""
    cost_delta: float
    """total cost new - old (NaN where one is missing)"""

    def differs(self, tol_m: float) -> bool:
        if self.status_changed or self.mode_changed or self.samples_changed:
            return True
        return bool(self.max_position_m > tol_m) if not math.isnan(self.max_position_m) else False


def compare_replies(old: PlanReply, new: PlanReply) -> ReplyDiff:
    a, b = old.trajectory, new.trajectory
    pos = speed = math.nan
    samples_changed = (a is None) != (b is None)
    if a is not None and b is not None:
        samples_changed = len(a.x) != len(b.x)
        n = min(len(a.x), len(b.x))
        if n:
            dx = np.asarray(a.x[:n]) - np.asarray(b.x[:n])
            dy = np.asarray(a.y[:n]) - np.asarray(b.y[:n])
            pos = float(np.max(np.hypot(dx, dy)))
            speed = float(np.max(np.abs(np.asarray(a.v[:n]) - np.asarray(b.v[:n]))))
    ca, cb = old.cost.get("total"), new.cost.get("total")
    return ReplyDiff(
        request_id=old.request_id,
        status_changed=old.status != new.status,
        mode_changed=old.mode != new.mode,
        samples_changed=samples_changed,
        max_position_m=pos,
        max_speed_ms=speed,
        cost_delta=(cb - ca) if ca is not None and cb is not None else math.nan,
    )


@dataclasses.dataclass
class ReplanReport:
    """The outcome of `--replan`: counts and the worst differences."""

    requests: int = 0
    replied: int = 0
    unanswered: int = 0
    no_recorded_reply: int = 0
    differing: int = 0
    status_changed: int = 0
    mode_changed: int = 0
    samples_changed: int = 0
    max_position_m: float = 0.0
    max_speed_ms: float = 0.0
    max_abs_cost_delta: float = 0.0
    tol_m: float = 1e-6
    worst: list[str] = dataclasses.field(default_factory=list)
    """request ids of the largest position differences (up to 5)"""

    def add(self, diff: ReplyDiff) -> None:
        self.replied += 1
        if diff.differs(self.tol_m):
            self.differing += 1
        self.status_changed += diff.status_changed
        self.mode_changed += diff.mode_changed
        self.samples_changed += diff.samples_changed
        if not math.isnan(diff.max_position_m):
            self.max_position_m = max(self.max_position_m, diff.max_position_m)
            self.max_speed_ms = max(self.max_speed_ms, diff.max_speed_ms)
        if not math.isnan(diff.cost_delta):
            self.max_abs_cost_delta = max(self.max_abs_cost_delta, abs(diff.cost_delta))

    def text(self) -> str:
        return (
            f"replanned {self.requests} recorded requests: {self.replied} replies, {self.differing} differ"
            f" (tolerance {self.tol_m:g} m); status changed {self.status_changed}, mode changed {self.mode_changed},"
            f" sample count changed {self.samples_changed}; max position difference {self.max_position_m:.3g} m,"
            f" max speed difference {self.max_speed_ms:.3g} m/s, max |total cost change| {self.max_abs_cost_delta:.3g};"
            f" unanswered {self.unanswered}, without a recorded reply {self.no_recorded_reply}"
        )
