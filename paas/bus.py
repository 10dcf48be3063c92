"""The Zenoh bus runtime shared by every PaaS service.

Services talk only over Zenoh, with msgpack-encoded msgspec Structs as payloads.
This module holds the few rules every service must follow, so each one gets them
right once:

* sessions run in client mode against a router, multicast scouting off;
* a queryable always replies (ok or a structured error) and then lets the query go;
* subscriber callbacks never crash on a bad payload (decode errors are counted);
* each running service holds a liveliness token at `keys.alive(service, instance)`;
* SIGTERM / SIGINT close the session cleanly (`ServiceRuntime`).

Key expressions always come from `schemas.keys`.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import hashlib
import json
import logging
import os
import re
import select
import signal
import socket
import threading
import time
import zlib
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Generic, TypeVar

import msgspec
import zenoh

from schemas import keys

log = logging.getLogger("paas.bus")

T = TypeVar("T")

CONNECT_ENV = "PAAS_ZENOH_CONNECT"
"""Comma-separated endpoints a client connects to when none are given explicitly."""

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
MODES = ("client", "peer", "router")

_ENDPOINT = re.compile(r"^[a-z][a-z0-9+-]*/\S+$")


def _enc_hook(obj: Any) -> Any:
    """numpy scalars and arrays (common in planner code) encode as plain numbers and lists."""
    tolist = getattr(obj, "tolist", None)
    if callable(tolist):
        return tolist()
    raise NotImplementedError(f"cannot encode objects of type {type(obj).__name__}")


_encoder = msgspec.msgpack.Encoder(enc_hook=_enc_hook)
_decoders: dict[Any, msgspec.msgpack.Decoder] = {}


# ---------------------------------------------------------------------------- errors


class BusError(Exception):
    """Base of the bus runtime's errors."""


class NoReplyError(BusError):
    """A query's reply stream ended empty: nothing on the bus serves that key."""


class QueryTimeoutError(BusError):
    """A queryable took the query but did not answer before the timeout."""


class QueryFailedError(BusError):
    """Only error replies (or undecodable replies) came back."""


class ServiceOverloadedError(BusError):
    """A served key's request queue is full; handed to `on_error` to build the reply."""


# ----------------------------------------------------------------------- identities


def default_instance_prefix() -> str:
    """`<hostname>-`, with characters that are not valid in a key chunk replaced by '-'."""
    host = re.sub(r"[^A-Za-z0-9_.\-]", "-", socket.gethostname()) or "host"
    return f"{host}-"


def default_instance() -> str:
    """Instance id of this process: `<hostname>-<pid>`."""
    return f"{default_instance_prefix()}{os.getpid()}"


def check_endpoint(endpoint: str) -> str:
    """Validate the shape `<protocol>/<address>` of a Zenoh endpoint, e.g. `tcp/127.0.0.1:7447`."""
    if not _ENDPOINT.match(endpoint):
        raise ValueError(f"invalid endpoint {endpoint!r}: expected <protocol>/<address>, e.g. {DEFAULT_CONNECT}")
    return endpoint


def default_connect() -> list[str]:
    """Endpoints from `$PAAS_ZENOH_CONNECT` (comma-separated), else the local router."""
    raw = os.environ.get(CONNECT_ENV, "")
    endpoints = [e.strip() for e in raw.split(",") if e.strip()]
    return endpoints or [DEFAULT_CONNECT]


# -------------------------------------------------------------------------- sessions


def make_config(
    *,
    mode: str = "client",
    connect: Sequence[str] | None = None,
    listen: Sequence[str] | None = None,
    connect_timeout: float | None = None,
) -> zenoh.Config:
    """Zenoh configuration of a PaaS process (multicast scouting always off).

    Clients and peers connect to `connect` (default: `default_connect()`); a router
    listens on `listen` (default `tcp/127.0.0.1:7447`) and connects only where told.
    `connect_timeout` (s) makes opening keep retrying the endpoints that long, e.g.
    while the router starts; None or 0 fails at once.
    """
    if mode not in MODES:
        raise ValueError(f"invalid mode {mode!r}: one of {MODES}")
    connect = list(connect or [])
    listen = list(listen or [])
    if mode == "client":
        if listen:
            raise ValueError("a client session cannot listen; run a router (paas router) instead")
        connect = connect or default_connect()
    elif mode == "peer":
        connect = connect or default_connect()
    else:
        listen = listen or [DEFAULT_LISTEN]
    for endpoint in (*connect, *listen):
        check_endpoint(endpoint)
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", "false")
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect_timeout:
        config.insert_json5("connect/timeout_ms", json.dumps(round(connect_timeout * 1000)))
    # Reconnect fast after a router restart: Zenoh's default first retry comes 1 s after the link drops,
    # then 3 s and 7 s; retrying every 0.1 s doubling up to 1 s keeps outages of any length under ~1 s
    # of extra delay (measured: ~0.02 s after the router is back, against ~0.7 s by default).
    config.insert_json5(
        "connect/retry", json.dumps({"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2})
    )
    return config


def open_session(
    connect: Sequence[str] | None = None,
    mode: str = "client",
    listen: Sequence[str] | None = None,
    *,
    connect_timeout: float | None = None,
) -> zenoh.Session:
    """Open a Zenoh session; raises zenoh.ZError when no router is reachable (within `connect_timeout` s)."""
    return zenoh.open(make_config(mode=mode, connect=connect, listen=listen, connect_timeout=connect_timeout))


# -------------------------------------------------------------------------- encoding


def encode(message: Any) -> bytes:
    """msgpack bytes of a msgspec Struct (or any msgpack-able value)."""
    return _encoder.encode(message)


def decoder(type_: Any) -> msgspec.msgpack.Decoder:
    """Cached msgpack decoder validating into `type_`."""
    dec = _decoders.get(type_)
    if dec is None:
        dec = _decoders[type_] = msgspec.msgpack.Decoder(type_)
    return dec


def decode(payload: bytes, type_: type[T]) -> T:
    """Decode and validate msgpack bytes into `type_` (raises msgspec.DecodeError/ValidationError)."""
    return decoder(type_).decode(payload)


def _payload_bytes(payload: zenoh.ZBytes | None) -> bytes:
    return payload.to_bytes() if payload is not None else b""


def _as_payload(message: Any) -> bytes:
    return message if isinstance(message, bytes | bytearray | memoryview) else encode(message)


def _congestion(block: bool) -> zenoh.CongestionControl:
    return zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP


# ------------------------------------------------------------------------ publishing


def publish(session: zenoh.Session, key: str, message: Any, *, block: bool = False) -> None:
    """Put one message (a Struct, or bytes as they are) on `key`.

    `block=True` uses CongestionControl.BLOCK: the put waits instead of dropping
    when the link is congested; use it where loss is unacceptable.
    """
    session.put(key, _as_payload(message), congestion_control=_congestion(block))


class TypedPublisher:
    """A declared publisher for a hot key: `put(struct)` encodes and sends."""

    def __init__(self, session: zenoh.Session, key: str, *, block: bool = False) -> None:
        self.key = key
        self._publisher = session.declare_publisher(key, congestion_control=_congestion(block))

    def put(self, message: Any) -> None:
        self._publisher.put(_as_payload(message))

    def undeclare(self) -> None:
        self._publisher.undeclare()


# ----------------------------------------------------------------------- subscribing


class TypedSubscriber(Generic[T]):
    """Subscriber decoding every sample into `type_` before calling `callback(message)`.

    A payload that does not decode, or a callback that raises, is counted and logged
    (`decode_errors`, `callback_errors`); the subscriber keeps running.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        type_: type[T],
        callback: Callable[[T], None],
    ) -> None:
        self.key = key
        self.received = 0
        self.decode_errors = 0
        self.callback_errors = 0
        self._decoder = decoder(type_)
        self._callback = callback
        self._subscriber = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.received += 1
        try:
            message = self._decoder.decode(_payload_bytes(sample.payload))
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            self.decode_errors += 1
            if _worth_logging(self.decode_errors):
                log.warning("%s: undecodable sample #%d on %s: %s", self.key, self.decode_errors, sample.key_expr, exc)
            return
        try:
            self._callback(message)
        except Exception:
            self.callback_errors += 1
            if _worth_logging(self.callback_errors):
                log.exception("%s: callback failed (#%d)", self.key, self.callback_errors)

    def undeclare(self) -> None:
        self._subscriber.undeclare()


def subscribe(session: zenoh.Session, key: str, type_: type[T], callback: Callable[[T], None]) -> TypedSubscriber[T]:
    """Subscribe to `key`, decoding each sample into `type_`; see `TypedSubscriber`."""
    return TypedSubscriber(session, key, type_, callback)


def _worth_logging(count: int) -> bool:
    """Log the 1st, 2nd, 4th, 8th... occurrence so a flood of bad input cannot flood the log."""
    return count & (count - 1) == 0


# -------------------------------------------------------------------------- querying


@dataclasses.dataclass(frozen=True, slots=True)
class RawReply:
    """One reply as bytes: `ok` replies carry the replier's key; error replies carry its error payload."""

    payload: bytes
    ok: bool = True
    key_expr: str | None = None

    def text(self) -> str:
        return self.payload.decode("utf-8", "replace")


def query_raw(
    session: zenoh.Session,
    key: str,
    payload: bytes | Any = b"",
    *,
    timeout: float,
    target: zenoh.QueryTarget | None = None,
) -> list[RawReply]:
    """Send one query and collect every reply until the stream ends (at most `timeout` s).

    No consolidation, so duplicate replies are visible; an empty list means nothing
    serves `key`. Zenoh reports an unanswered query as one error reply "Timeout".
    """
    return [_raw_reply(reply) for reply in _get(session, key, payload, timeout, target)]


def _get(session: zenoh.Session, key: str, payload: bytes | Any, timeout: float, target: zenoh.QueryTarget | None):
    """The reply stream of one unconsolidated query (duplicates visible)."""
    kwargs: dict[str, Any] = {"payload": _as_payload(payload), "timeout": timeout}
    kwargs["consolidation"] = zenoh.ConsolidationMode.NONE
    if target is not None:
        kwargs["target"] = target
    return session.get(key, **kwargs)


def _raw_reply(reply: zenoh.Reply) -> RawReply:
    if reply.ok is not None:
        return RawReply(_payload_bytes(reply.ok.payload), True, str(reply.ok.key_expr))
    return RawReply(_payload_bytes(reply.err.payload), False, None)


def is_timeout(reply: RawReply) -> bool:
    """Whether an error reply is Zenoh's query timeout."""
    return not reply.ok and "timeout" in reply.text().lower()


def raise_for_replies(key: str, replies: Sequence[RawReply], timeout: float) -> list[RawReply]:
    """The ok replies; raise NoReplyError / QueryTimeoutError / QueryFailedError when there are none."""
    good = [r for r in replies if r.ok]
    if good:
        return good
    if not replies:
        raise NoReplyError(f"nothing serves {key}")
    if any(is_timeout(r) for r in replies):
        raise QueryTimeoutError(f"no reply on {key} within {timeout:g} s")
    raise QueryFailedError(f"{key}: " + "; ".join(r.text() for r in replies))


def query_first(
    session: zenoh.Session,
    key: str,
    payload: bytes | Any = b"",
    *,
    timeout: float,
    target: zenoh.QueryTarget | None = None,
) -> RawReply:
    """Send one query and return its first ok reply as soon as it arrives (at most `timeout` s).

    Unlike `query_raw`, it does not wait for the end of the reply stream (the final message of every
    matching queryable, e.g. replicas that let the query go): the rest of the stream is dropped.
    Raises NoReplyError / QueryTimeoutError / QueryFailedError as `raise_for_replies` does.
    """
    errors = []
    for reply in _get(session, key, payload, timeout, target):
        raw = _raw_reply(reply)
        if raw.ok:
            return raw
        errors.append(raw)
    raise_for_replies(key, errors, timeout)
    raise AssertionError("unreachable: raise_for_replies raises without ok replies")


class FirstReplyQuerier:
    """A declared querier on one hot key: `ask(payload)` returns the bytes of the first ok reply.

    The same answers and errors as `query_first` (NoReplyError / QueryTimeoutError /
    QueryFailedError) with a fixed `timeout`, minus the per-query work of `session.get`
    (key resolution, routing set-up) and of building a `RawReply` (with its key string) for
    every reply: measured 0.01-0.03 ms less client CPU per query. For clients that ask one key
    again and again (the planner client); `undeclare()` when done.
    """

    def __init__(
        self, session: zenoh.Session, key: str, *, timeout: float, target: zenoh.QueryTarget | None = None
    ) -> None:
        self.key, self.timeout = key, timeout
        kwargs: dict[str, Any] = {"consolidation": zenoh.ConsolidationMode.NONE, "timeout": timeout}
        if target is not None:
            kwargs["target"] = target
        self._querier = session.declare_querier(key, **kwargs)

    def ask(self, payload: bytes | Any = b"", *, sent: Callable[[], None] | None = None) -> bytes:
        """Send one query; the first ok reply's payload as soon as it arrives (the rest of the stream is dropped).

        `sent()`, if given, runs once the query has left and before the wait for its reply (work that can
        overlap the answer's computation, e.g. recording the request)."""
        errors = []
        replies = self._querier.get(payload=_as_payload(payload))
        if sent is not None:
            sent()
        for reply in replies:
            ok = reply.ok
            if ok is not None:
                return _payload_bytes(ok.payload)
            errors.append(_raw_reply(reply))
        raise_for_replies(self.key, errors, self.timeout)
        raise AssertionError("unreachable: raise_for_replies raises without ok replies")

    def undeclare(self) -> None:
        with contextlib.suppress(Exception):
            self._querier.undeclare()


def query(
    session: zenoh.Session,
    key: str,
    request: bytes | Any,
    reply_type: type[T],
    *,
    timeout: float,
    target: zenoh.QueryTarget | None = None,
) -> list[T]:
    """Send one query and return the decoded ok replies (at least one).

    Raises NoReplyError when nothing serves the key, QueryTimeoutError when nobody answered in
    time, QueryFailedError when only error or undecodable replies came back.
    """
    replies = raise_for_replies(key, query_raw(session, key, request, timeout=timeout, target=target), timeout)
    dec = decoder(reply_type)
    decoded, problems = [], []
    for reply in replies:
        try:
            decoded.append(dec.decode(reply.payload))
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            problems.append(f"undecodable reply from {reply.key_expr}: {exc}")
    if not decoded:
        raise QueryFailedError(f"{key}: " + "; ".join(problems))
    return decoded


# --------------------------------------------------------------------------- serving


class ReplicaShard:
    """Picks, among the live replicas of a service, the one that answers a given query.

    Zenoh does not load-balance queries: with target BEST_MATCHING every matching
    queryable that is not `complete` receives each query (a `complete` one would win
    every query instead). So every replica sees every query and exactly one answers:
    the owner by rendezvous hashing of the payload over the replicas alive now (from
    their liveliness tokens, plus this replica itself). The others let the query go
    unanswered, which ends their part of the reply stream at once.

    Views converge within one token propagation. While they differ, a query may get
    two replies (a replica joining, or leaving gracefully: see ServiceRuntime's
    leave grace) but never none, except right after a replica crashed.
    """

    def __init__(self, session: zenoh.Session, service: str, instance: str, *, timeout: float = 2.0) -> None:
        self.service, self.instance = service, instance
        self._prefix = keys.alive(service, instance)[: -len(instance)]
        self._lock = threading.Condition()
        self._members: set[str] = {instance}
        self._gone: set[str] = set()
        selector = keys.alive_of(service)
        self._sub = session.liveliness().declare_subscriber(selector, self._on_token, history=True)
        for reply in session.liveliness().get(selector, timeout=timeout):  # synchronous snapshot
            if reply.ok is not None:
                self._add(str(reply.ok.key_expr))

    def _instance_of(self, key: str) -> str | None:
        return key[len(self._prefix) :] if key.startswith(self._prefix) else None

    def _add(self, key: str) -> None:
        member = self._instance_of(key)
        with self._lock:
            if member and member not in self._gone:
                self._members.add(member)
                self._lock.notify_all()

    def _on_token(self, sample: zenoh.Sample) -> None:
        member = self._instance_of(str(sample.key_expr))
        if not member or member == self.instance:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._gone.discard(member)
                self._members.add(member)
            else:
                self._members.discard(member)
                self._gone.add(member)  # a late snapshot reply must not resurrect it
            self._lock.notify_all()

    @property
    def members(self) -> list[str]:
        with self._lock:
            return sorted(self._members | {self.instance})

    def wait_for_members(self, expected: Iterable[str], timeout: float) -> bool:
        """Until the view is exactly `expected` (tests, diagnostics); False on timeout."""
        want = set(expected)
        with self._lock:
            return self._lock.wait_for(lambda: (self._members | {self.instance}) == want, timeout=timeout)

    def owner(self, payload: bytes) -> str:
        """The replica that answers `payload` in this replica's view."""
        digest = zlib.crc32(payload).to_bytes(4, "little")
        return max(self.members, key=lambda m: hashlib.blake2b(digest + m.encode(), digest_size=8).digest())

    def owns(self, payload: bytes) -> bool:
        return self.owner(payload) == self.instance

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._sub.undeclare()


class Served:
    """A queryable that always replies: `handler(payload) -> reply bytes`, run on this object's threads.

    Replies go on the query's own key: the handler's bytes, or `on_error(exc)` when the handler
    raises or the request queue is full (`ServiceOverloadedError`), or a Zenoh error reply when
    even `on_error` fails; then the query is dropped so the querier's stream ends at once.
    Declared not `complete`; with a `shard`, several replicas serve the key and exactly one of
    them answers each query.

    No hand-off on the fast path: Zenoh puts queries into the queryable's FIFO channel, and
    `workers + 1` threads wait on it. The thread that takes a query handles it itself while
    fewer than `workers` handlers run (an idle service answers on the thread Zenoh woke: no
    hand-off to a worker, whose wake-up and GIL switch cost 0.07 ms p50 of latency and ~0.15 ms
    of CPU per query, measured; see docs/planner-performance.md); otherwise it
    queues the query (up to `queue_size`, answered in order by the threads finishing a handler)
    or, when the queue is full, answers `on_error(ServiceOverloadedError)` at once. So one
    thread always waits on the channel, Zenoh's own threads never run a handler, and overload
    is answered without waiting for a handler to finish.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        handler: Callable[[bytes], bytes],
        on_error: Callable[[BaseException], bytes],
        *,
        workers: int = 1,
        queue_size: int = 64,
        shard: ReplicaShard | None = None,
    ) -> None:
        if workers < 1 or queue_size < 1:
            raise ValueError("workers and queue_size must be >= 1")
        self.key = key
        self.shard = shard
        self.served = 0
        self.skipped = 0
        self.handler_errors = 0
        self.rejected = 0
        self.workers = workers
        self.queue_size = queue_size
        self._handler = handler
        self._on_error = on_error
        self._lock = threading.Condition()
        self._pending: collections.deque[zenoh.Query] = collections.deque()
        self._active = 0  # threads running a handler (at most `workers`)
        self._closed = False
        # Zenoh blocks its receiving thread when this channel is full: far more room than the queue,
        # since one of our threads always waits on it and moves queries to the queue (or rejects them).
        channel = zenoh.handlers.FifoChannel(max(256, 4 * queue_size))
        self._queryable = session.declare_queryable(key, channel, complete=False)
        self._channel = self._queryable.handler  # recv on the handler, not the queryable: undeclare stays possible
        self._threads = [
            threading.Thread(target=self._take, name=f"serve-{key}-{i}", daemon=True) for i in range(workers + 1)
        ]
        for thread in self._threads:
            thread.start()

    @property
    def pending(self) -> int:
        """Queries waiting in the queue (not counting those being handled)."""
        with self._lock:
            return len(self._pending)

    def _take(self) -> None:
        """One thread: take queries from the channel until it closes (queryable undeclared, session closed)."""
        while True:
            try:
                q = self._channel.recv()
            except Exception:  # zenoh.ZError "channel is empty and closed"
                return
            try:
                self._dispatch(q)
            except Exception:  # never lose the thread: one always has to wait on the channel
                log.exception("%s: dispatch failed", self.key)
                with contextlib.suppress(Exception):
                    q.drop()

    def _dispatch(self, q: zenoh.Query) -> None:
        if self.shard is not None and not self.shard.owns(_payload_bytes(q.payload)):
            with self._lock:
                self.skipped += 1
            q.drop()  # another replica answers it; dropping ends our part of the stream
            return
        with self._lock:
            if self._closed:
                q.drop()  # shutting down: nothing more is taken; the stream ends without this replica
                return
            run = self._active < self.workers
            if run:
                self._active += 1  # handled on this thread: no hand-off, no second wake-up
            elif len(self._pending) < self.queue_size:
                self._pending.append(q)  # a thread running a handler takes it when it finishes
                return
            else:
                self.rejected += 1
        if run:
            self._run(q)
        else:
            self._answer(q, self._overloaded)  # at once: this thread goes straight back to the channel

    def _overloaded(self, _payload: bytes) -> bytes:
        return self._on_error(ServiceOverloadedError(f"{self.key}: request queue is full"))

    def _run(self, q: zenoh.Query | None) -> None:
        """Handle `q`, then every queued query, then give the handler slot back."""
        while q is not None:
            self._answer(q, self._handler)
            with self._lock:
                if self._pending:
                    q = self._pending.popleft()
                else:
                    q = None
                    self._active -= 1
                    self._lock.notify_all()

    def _answer(self, q: zenoh.Query, handler: Callable[[bytes], bytes]) -> None:
        try:
            try:
                reply = handler(_payload_bytes(q.payload))
            except Exception as exc:
                with self._lock:
                    self.handler_errors += 1
                log.exception("%s: handler failed", self.key)
                reply = self._on_error(exc)
            q.reply(q.key_expr, reply)
            with self._lock:
                self.served += 1
        except Exception as exc:
            log.exception("%s: could not reply; sending an error reply", self.key)
            with contextlib.suppress(Exception):
                q.reply_err(f"{self.key}: internal error: {type(exc).__name__}: {exc}")
        finally:
            q.drop()

    def close(self, *, undeclare: bool = False, timeout: float = 10.0) -> None:
        """Stop taking queries, answer those already queued, wait (up to `timeout` s) for the handlers.

        The queryable itself stays declared (queries arriving now are let go
        unanswered) and disappears when the session closes: in zenoh 1.10.2,
        undeclaring a queryable and then closing its session leaves the router
        waiting for a final reply to later queries on that key from sessions that
        queried before, so they end in "Timeout". Pass `undeclare=True` only for a
        session that stays open. The threads waiting on the channel end when it
        closes: with `undeclare=True` they are joined here; after the session's
        close, `join()` them (ServiceRuntime does).
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
        if undeclare:
            with contextlib.suppress(Exception):
                self._queryable.undeclare()
        if self.shard is not None:
            self.shard.close()
        with self._lock:
            self._lock.wait_for(lambda: self._active == 0 and not self._pending, timeout=timeout)
        if undeclare:
            self.join(timeout)

    def join(self, timeout: float = 5.0) -> bool:
        """Wait until the threads have left the channel (closed by undeclare or the session's close).

        Call it after closing the session and before the process exits: a daemon thread that wakes
        in Zenoh's code while the interpreter finalizes is ended by a forced unwind that aborts the
        process (SIGABRT instead of exit 0). False if one is still waiting at `timeout` s.
        """
        deadline = time.monotonic() + timeout
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(max(0.0, deadline - time.monotonic()))
        return not any(thread.is_alive() for thread in self._threads)


def serve(
    session: zenoh.Session,
    key: str,
    handler: Callable[[bytes], bytes],
    on_error: Callable[[BaseException], bytes],
    **kwargs: Any,
) -> Served:
    """Declare an always-replying queryable on `key`; see `Served`."""
    return Served(session, key, handler, on_error, **kwargs)


def declare_alive(session: zenoh.Session, service: str, instance: str) -> zenoh.LivelinessToken:
    """Liveliness token of one running service instance at `keys.alive(service, instance)`."""
    return session.liveliness().declare_token(keys.alive(service, instance))


def alive_instances(session: zenoh.Session, service: str, *, timeout: float = 1.0) -> list[str]:
    """Instance ids of `service` whose liveliness tokens are on the bus now."""
    prefix = keys.alive(service, "x")[:-1]
    found = []
    for reply in session.liveliness().get(keys.alive_of(service), timeout=timeout):
        if reply.ok is not None:
            key = str(reply.ok.key_expr)
            found.append(key[len(prefix) :] if key.startswith(prefix) else key)
    return sorted(set(found))


# --------------------------------------------------------------------------- runtime


class ServiceRuntime:
    """Life cycle of one service process: session, liveliness, signals, clean shutdown.

    with ServiceRuntime("planner", instance, connect=endpoints) as rt:
        rt.serve(keys.PLANNER_PLAN, handler, on_error, replicated=True)
        rt.declare_alive()          # last: readiness means everything is declared
        rt.wait()                   # until SIGTERM / SIGINT / request_stop()

    On exit the liveliness token goes first; replicated queryables keep answering
    for `leave_grace` seconds while the other replicas learn that this one left
    (so no query goes unanswered), then queryables drain, subscribers and the
    session close. Signal handlers are installed only when entered on the main
    thread, and restored on exit.
    """

    def __init__(
        self,
        service: str,
        instance: str | None = None,
        *,
        connect: Sequence[str] | None = None,
        mode: str = "client",
        listen: Sequence[str] | None = None,
        session: zenoh.Session | None = None,
        connect_timeout: float | None = None,
        leave_grace: float = 0.25,
        signals: Iterable[int] = (signal.SIGTERM, signal.SIGINT),
    ) -> None:
        self.service = service
        self.instance = instance or default_instance()
        keys.alive(service, self.instance)  # validates both names before anything opens
        self._connect, self._mode, self._listen = connect, mode, listen
        self._connect_timeout = connect_timeout
        self.leave_grace = leave_grace
        self._session = session
        self._own_session = session is None
        self._signals = tuple(signals)
        self._previous: dict[int, Any] = {}
        self._served: list[Served] = []
        self._undeclarables: list[Any] = []
        self._token: zenoh.LivelinessToken | None = None
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self.stop_reason = ""

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise RuntimeError("ServiceRuntime is not entered")
        return self._session

    def __enter__(self) -> ServiceRuntime:
        if threading.current_thread() is threading.main_thread():
            for signum in self._signals:
                self._previous[signum] = signal.signal(signum, self._on_signal)
        try:
            if self._session is None:
                self._session = open_session(
                    self._connect, self._mode, self._listen, connect_timeout=self._connect_timeout
                )
        except BaseException:
            self._restore_signals()
            raise
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _on_signal(self, signum: int, _frame: object) -> None:
        self.request_stop(signal.Signals(signum).name)

    def request_stop(self, reason: str = "requested") -> None:
        """Make `wait()` return; safe from signal handlers and other threads."""
        if not self._stop.is_set():
            self.stop_reason = reason
        self._stop.set()
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def serve(
        self,
        key: str,
        handler: Callable[[bytes], bytes],
        on_error: Callable[[BaseException], bytes],
        *,
        replicated: bool = False,
        **kw: Any,
    ) -> Served:
        """Serve `key`; `replicated=True` shares it with the other instances of this service."""
        if replicated:
            kw["shard"] = ReplicaShard(self.session, self.service, self.instance)
        served = serve(self.session, key, handler, on_error, **kw)
        self._served.append(served)
        return served

    def subscribe(self, key: str, type_: type[T], callback: Callable[[T], None]) -> TypedSubscriber[T]:
        sub = subscribe(self.session, key, type_, callback)
        self._undeclarables.append(sub)
        return sub

    def publisher(self, key: str, *, block: bool = False) -> TypedPublisher:
        pub = TypedPublisher(self.session, key, block=block)
        self._undeclarables.append(pub)
        return pub

    def declare_alive(self) -> str:
        """Declare this instance's liveliness token; returns its key."""
        if self._token is None:
            self._token = declare_alive(self.session, self.service, self.instance)
        return keys.alive(self.service, self.instance)

    def wait(self, *, tick: Callable[[], None] | None = None, every: float = 10.0) -> str:
        """Block until a stop is requested, calling `tick()` every `every` seconds; returns the reason."""
        next_tick = time.monotonic() + every
        while not self._stop.is_set():
            remaining = max(0.0, next_tick - time.monotonic()) if tick else None
            ready, _, _ = select.select([self._wake_r], [], [], remaining)
            if ready:
                with contextlib.suppress(OSError):
                    os.read(self._wake_r, 4096)
            if tick and time.monotonic() >= next_tick:
                next_tick += every
                try:
                    tick()
                except Exception:
                    log.exception("periodic tick failed")
        return self.stop_reason

    def close(self) -> None:
        """Undeclare everything this runtime declared and close its session (idempotent)."""
        if self._token is not None:
            with contextlib.suppress(Exception):
                self._token.undeclare()
            self._token = None
            if any(served.shard is not None for served in self._served):
                time.sleep(self.leave_grace)  # the other replicas take over meanwhile
        served_list, self._served = self._served, []
        for served in served_list:
            served.close()
        for item in self._undeclarables:
            with contextlib.suppress(Exception):
                item.undeclare()
        self._undeclarables.clear()
        if self._own_session and self._session is not None and not self._session.is_closed():
            self._session.close()
            for served in served_list:  # their threads leave the closed channel before the interpreter exits
                if not served.join(5.0):
                    log.warning("%s: serving threads still waiting after the session closed", served.key)
        self._restore_signals()
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._wake_r = self._wake_w = -1

    def _restore_signals(self) -> None:
        for signum, previous in self._previous.items():
            with contextlib.suppress(Exception):
                signal.signal(signum, previous)
        self._previous.clear()


# ------------------------------------------------------------------ start-up fetches


def retry_until(
    rt: ServiceRuntime, what: str, fetch: Callable[[], T | None], deadline: float, *, session: str = ""
) -> T | None:
    """Call `fetch()` until it returns non-None; None when a stop is requested first.

    Bus errors (nothing serves the key yet, timeouts, error replies) are logged and retried with a
    delay doubling from 0.2 s to 2 s; past `deadline` (a `time.monotonic()` instant) a TimeoutError
    names `what` and the session.
    """
    delay = 0.2
    while not rt.stopping:
        try:
            result = fetch()
            if result is not None:
                return result
        except BusError as exc:
            log.info("waiting for the %s: %s", what, exc)
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {what} for session {session or '?'} before the start-up deadline")
        time.sleep(delay)
        delay = min(delay * 2.0, 2.0)
    return None


def fetch_map_text(rt: ServiceRuntime, session: str, *, timeout: float, deadline: float) -> str | None:
    """The session's OpenDRIVE text (`keys.session_map`, MapRequest -> MapReply.xodr), retried until `deadline`.

    None when a stop is requested first; TimeoutError past the deadline. An error reply or an empty map
    counts as not there yet.
    """
    from schemas.session import MapReply, MapRequest

    def once() -> str:
        (reply,) = query(rt.session, keys.session_map(session), MapRequest(), MapReply, timeout=timeout)[:1]
        if reply.status != "ok" or not reply.xodr:
            detail = reply.error.message if reply.error else "empty map"
            raise QueryFailedError(f"map of session {session}: {reply.status}: {detail}")
        return reply.xodr

    return retry_until(rt, "map", once, deadline, session=session)


def fetch_road_map(rt: ServiceRuntime, session: str, *, timeout: float, deadline: float):
    """The session's map parsed into a `paas.maps.RoadMap` (see `fetch_map_text`); None when stopped first."""
    from paas.maps import RoadMap, parse_xodr

    text = fetch_map_text(rt, session, timeout=timeout, deadline=deadline)
    return None if text is None else RoadMap(parse_xodr(text))


def fetch_route(rt: ServiceRuntime, session: str, *, timeout: float, deadline: float):
    """The session's `schemas.session.Route` (query on `keys.session_route`), retried until `deadline`.

    None when a stop is requested first; TimeoutError past the deadline. Subscribe to the same key
    before calling it to learn of later route changes.
    """
    from schemas.session import Route

    def once() -> Route:
        return query(rt.session, keys.session_route(session), b"", Route, timeout=timeout)[0]

    return retry_until(rt, "route", once, deadline, session=session)
