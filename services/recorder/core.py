"""MCAP writing of bus messages, without Zenoh: one channel per key, msgpack payloads, JSON Schemas.

Durability (mcap 1.6.0, what this relies on): the Writer buffers messages in a chunk and writes the
chunk (plus its message indexes) to the stream once it exceeds `chunk_size` bytes, or when the public
`Writer.flush()` is called, which finalises the open chunk and flushes the Python buffer to the OS.
`McapRecorder` calls `flush()` at most every `flush_period` seconds (on write, and from `poll()`, which
the service calls on a timer). After a SIGKILL every chunk written by then is in the file (the OS has
it; no fsync, so a power loss may lose more) but the summary and footer are missing: `read_messages()`
reads such a file front to back and stops at the torn tail. At most the last `flush_period` seconds
(or one `chunk_size` of data) are lost. `close()` writes the summary (chunk indexes, statistics) and
footer, so a cleanly closed file is indexed for seeking readers.
"""

from __future__ import annotations

import contextlib
import json
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO, Literal

import msgspec
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer

from schemas import keys
from schemas.jsonschema_export import MESSAGES, render

MESSAGE_ENCODING = "msgpack"
SCHEMA_ENCODING = "jsonschema"
UNKNOWN_SCHEMA_NAME = "unknown"
UNKNOWN_SCHEMA = b"{}"
"""Permissive JSON Schema of keys with no known message type (still recorded)."""

Compression = Literal["zstd", "lz4", "none"]
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

_PROBE = "x"


def _suffix(make_key: Callable[[str], str]) -> str:
    """The part of a session key below the session id, e.g. 'agent/trajectory' (from schemas.keys)."""
    return make_key(_PROBE)[len(keys.session(_PROBE)) + 1 :]


SESSION_CHANNELS: tuple[tuple[str, str], ...] = (
    ("session_clock", "session_tick"),
    ("session_ground_truth", "session_ground_truth"),
    ("session_route", "session_route"),
    ("session_metrics", "session_metrics"),
    ("session_agent_trajectory", "session_agent_command"),
    ("session_planner_request", "plan_request"),
    ("session_planner_reply", "plan_reply"),
    ("session_predictions", "session_predictions"),
    ("session_map", "session_map_reply"),  # a queryable: the recorder queries it once per session
    ("session_lidar", "session_lidar"),
    ("session_detections", "session_detections"),
    ("session_tracks", "session_tracks"),
    ("session_camera", "session_camera"),
    ("session_light_observations", "session_light_observations"),
    ("session_gnss", "session_gnss"),
    ("session_imu", "session_imu"),
    ("session_speedometer", "session_speedometer"),
    ("session_ego_estimate", "session_ego_estimate"),
)
"""(schemas.keys helper, schemas.jsonschema_export.MESSAGES name) of every typed session channel."""


def _key_table() -> list[tuple[str, str, type]]:
    """(key suffix, schema name, type), longest suffix first; channels whose helper or message is absent skipped."""
    table = [
        (_suffix(getattr(keys, helper)), name, MESSAGES[name])
        for helper, name in SESSION_CHANNELS
        if hasattr(keys, helper) and name in MESSAGES
    ]
    return sorted(table, key=lambda row: -len(row[0]))


KEY_TABLE = _key_table()


def message_type_of(key: str) -> tuple[str, type] | None:
    """(schema name, message type) of a key by its last path part(s); None when unknown."""
    for suffix, name, type_ in KEY_TABLE:
        if key == suffix or key.endswith("/" + suffix):
            return name, type_
    return None


def session_id_of(key: str) -> str | None:
    """The session id of a key below keys.SESSION_PREFIX, else None."""
    prefix = keys.SESSION_PREFIX + "/"
    if not key.startswith(prefix):
        return None
    return key[len(prefix) :].split("/", 1)[0] or None


class _Stamped(msgspec.Struct):
    """Just the `stamp` of a message (every other field is skipped on decode)."""

    stamp: float | None = None


_stamp_decoder = msgspec.msgpack.Decoder(_Stamped)


def publish_time_ns(payload: bytes, log_time_ns: int) -> int:
    """The message's own `stamp` (s) in ns; `log_time_ns` when it has none or it does not decode."""
    try:
        stamp = _stamp_decoder.decode(payload).stamp
    except (msgspec.DecodeError, msgspec.ValidationError):
        return log_time_ns
    if stamp is None or not (0.0 <= stamp < 1.8e10):  # NaN, negative or absurd: not a uint64 of ns
        return log_time_ns
    return round(stamp * 1e9)


class McapRecorder:
    """Writes (key, msgpack payload, receive time) to an MCAP file; thread-safe; `close()` finalises."""

    def __init__(
        self,
        path: str | Path | BinaryIO,
        *,
        chunk_size: int = 1024 * 1024,
        flush_period: float = 1.0,
        compression: Compression = "zstd",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = path
        self.flush_period = flush_period
        self.counts: Counter[str] = Counter()
        self.dropped = 0
        self._clock = clock
        self._lock = threading.Lock()
        self._stream: Any = open(path, "wb") if isinstance(path, str | Path) else path  # noqa: SIM115
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=_COMPRESSION[compression])
        self._writer.start(profile="", library="paas-recorder")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._pending = 0
        self._last_flush = clock()
        self._closed = False

    def _schema_id(self, key: str) -> int:
        known = message_type_of(key)
        name = known[0] if known else UNKNOWN_SCHEMA_NAME
        sid = self._schemas.get(name)
        if sid is None:
            data = render(name, known[1]).encode() if known else UNKNOWN_SCHEMA
            sid = self._schemas[name] = self._writer.register_schema(name, SCHEMA_ENCODING, data)
        return sid

    def _channel_id(self, key: str) -> int:
        cid = self._channels.get(key)
        if cid is None:
            cid = self._channels[key] = self._writer.register_channel(key, MESSAGE_ENCODING, self._schema_id(key))
        return cid

    def write(self, key: str, payload: bytes, log_time_ns: int) -> bool:
        """Record one message; False (counted in `dropped`) once closed."""
        publish = publish_time_ns(payload, log_time_ns)
        with self._lock:
            if self._closed:
                self.dropped += 1
                return False
            cid = self._channel_id(key)
            self._writer.add_message(
                cid, log_time=log_time_ns, data=payload, publish_time=publish, sequence=self.counts[key]
            )
            self.counts[key] += 1
            self._pending += 1
            self._maybe_flush()
        return True

    def _maybe_flush(self) -> None:
        if self._pending and self._clock() - self._last_flush >= self.flush_period:
            self._flush()

    def _flush(self) -> None:
        self._writer.flush()  # finalises the open chunk, writes it and its indexes, flushes the stream
        self._pending = 0
        self._last_flush = self._clock()

    def poll(self) -> None:
        """Flush the open chunk when the flush period has passed (call on a timer)."""
        with self._lock:
            if not self._closed:
                self._maybe_flush()

    def flush(self) -> None:
        """Write the open chunk now."""
        with self._lock:
            if not self._closed:
                self._flush()

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Write the last chunk, the summary (indexes, statistics) and the footer; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.finish()
            self._stream.flush()
            if isinstance(self.path, str | Path):
                self._stream.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def read_messages(path: str | Path) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Messages of an MCAP file in file order, also of one cut short (crash): stops at the torn tail."""
    with open(path, "rb") as f:
        reader = NonSeekingReader(f)
        with contextlib.suppress(McapError, struct.error, EOFError, ValueError):
            yield from reader.iter_messages(log_time_order=False)


def messages_of_type(path: str | Path, message_type: type) -> list:
    """Every message of a recording whose channel carries `message_type`, decoded, in file order."""
    out = []
    for _, channel, message in read_messages(path):
        known = message_type_of(channel.topic)
        if known is not None and known[1] is message_type:
            out.append(msgspec.msgpack.decode(message.data, type=message_type))
    return out


def schema_json(schema: Schema | None) -> Any:
    """The JSON Schema document of a recorded channel."""
    return json.loads(schema.data) if schema is not None and schema.data else {}
