"""paas.bus against a real router: serving always replies, typed pub/sub survives bad payloads, runtime life cycle."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

import msgspec
import pytest

from paas import bus
from schemas import keys
from schemas.common import Struct
from tests.support.wire import GatedHandler, ask

pytestmark = pytest.mark.contract


class Ping(Struct, kw_only=True):
    n: int
    note: str = ""


def _fail(_payload: bytes) -> bytes:
    raise RuntimeError("handler exploded")


def test_serve_replies_once_with_handler_output(router):
    served = bus.serve(router.session, keys.session("bus", "echo"), lambda p: b"echo:" + p, lambda e: b"err")
    try:
        replies = ask(router.session, b"abc", key=keys.session("bus", "echo"))
        assert replies.ok == [b"echo:abc"] and not replies.errors
        assert served.served == 1
    finally:
        served.close()


def test_serve_replies_with_on_error_when_handler_raises_and_keeps_serving(router):
    key = keys.session("bus", "boom")
    seen: list[BaseException] = []

    def on_error(exc: BaseException) -> bytes:
        seen.append(exc)
        return b"generic error"

    calls = iter([_fail, lambda p: b"fine"])
    served = bus.serve(router.session, key, lambda p: next(calls)(p), on_error)
    try:
        assert ask(router.session, b"1", key=key).ok == [b"generic error"]
        assert isinstance(seen[0], RuntimeError)
        assert ask(router.session, b"2", key=key).ok == [b"fine"]
        assert served.handler_errors == 1 and served.served == 2
    finally:
        served.close()


def test_serve_sends_error_reply_when_on_error_fails_too(router):
    key = keys.session("bus", "double-fault")

    def bad_on_error(exc: BaseException) -> bytes:
        raise ValueError("on_error exploded")

    served = bus.serve(router.session, key, _fail, bad_on_error)
    try:
        replies = ask(router.session, b"x", key=key, timeout=5)
        assert replies.count == 1 and not replies.ok
        assert "internal error" in replies.errors[0] and "Timeout" not in replies.errors[0]
    finally:
        served.close()


def test_full_queue_is_answered_with_overloaded_error(router):
    key = keys.session("bus", "slow")
    slow = GatedHandler()
    started, release = slow.started, slow.release
    served = bus.serve(router.session, key, slow, lambda e: type(e).__name__.encode(), queue_size=1)
    try:
        first = router.session.get(key, payload=b"1", timeout=10)
        assert started.wait(5)
        second = router.session.get(key, payload=b"2", timeout=10)  # queued
        third = ask(router.session, b"3", key=key)  # queue full: answered at once
        assert third.ok == [b"ServiceOverloadedError"]
        release.set()
        assert [r.ok.payload.to_bytes() for r in first] == [b"done:1"]
        assert [r.ok.payload.to_bytes() for r in second] == [b"done:2"]
        assert served.rejected == 1
    finally:
        release.set()
        served.close()


def test_typed_query_helpers(router):
    key = keys.session("bus", "typed")
    served = bus.serve(
        router.session, key, lambda p: bus.encode(Ping(n=bus.decode(p, Ping).n + 1)), lambda e: b"", workers=2
    )
    try:
        assert bus.query(router.session, key, Ping(n=41), Ping, timeout=5) == [Ping(n=42)]
        raw = bus.query_raw(router.session, key, Ping(n=1), timeout=5)
        assert len(raw) == 1 and raw[0].ok and raw[0].key_expr == key
        assert msgspec.msgpack.decode(raw[0].payload) == {"n": 2, "note": ""}
        with pytest.raises(bus.NoReplyError):
            bus.query(router.session, keys.session("bus", "nobody"), Ping(n=1), Ping, timeout=5)
    finally:
        served.close()


def test_query_first_returns_at_the_first_reply_without_waiting_for_the_stream_end(router):
    key = keys.session("bus", "first")
    held: list = []
    # a second queryable on the key that holds every query 1.5 s before letting it go (no reply)
    slow = router.session.declare_queryable(key, held.append, complete=False)
    served = bus.serve(router.session, key, lambda p: b"fast:" + p, lambda e: b"")
    try:
        t0 = time.perf_counter()
        first = bus.query_first(router.session, key, b"x", timeout=5)
        took = time.perf_counter() - t0
        assert first.ok and first.payload == b"fast:x" and first.key_expr == key
        assert took < 1.0, took
        t0 = time.perf_counter()
        threading.Timer(1.5, lambda: [q.drop() for q in list(held)]).start()
        raw = bus.query_raw(router.session, key, b"y", timeout=5)  # waits for the held query's end
        assert [r.payload for r in raw if r.ok] == [b"fast:y"] and time.perf_counter() - t0 > 1.0
        with pytest.raises(bus.NoReplyError):
            bus.query_first(router.session, keys.session("bus", "nobody-first"), b"", timeout=5)
        mute = router.session.declare_queryable(keys.session("bus", "mute"), held.append, complete=False)
        try:
            with pytest.raises(bus.QueryTimeoutError):
                bus.query_first(router.session, keys.session("bus", "mute"), b"", timeout=0.3)
        finally:
            mute.undeclare()
    finally:
        for q in held:
            with contextlib.suppress(Exception):
                q.drop()
        served.close()
        slow.undeclare()


def test_typed_subscriber_counts_bad_payloads_and_keeps_going(router):
    key = keys.session("bus", "topic")
    got: list[Ping] = []
    done = threading.Event()

    def on_ping(msg: Ping) -> None:
        got.append(msg)
        if msg.n == 2:
            done.set()
        if msg.n == 1:
            raise RuntimeError("callback bug")

    sub = bus.subscribe(router.session, key, Ping, on_ping)
    publisher = bus.TypedPublisher(router.session, key, block=True)
    try:
        publisher.put(b"\xc1 garbage")
        publisher.put(bus.encode({"n": "not an int"}))
        publisher.put(Ping(n=1))
        bus.publish(router.session, key, Ping(n=2, note="last"), block=True)
        assert done.wait(5)
        assert [m.n for m in got] == [1, 2]
        assert sub.decode_errors == 2 and sub.callback_errors == 1 and sub.received == 4
    finally:
        publisher.undeclare()
        sub.undeclare()


def test_runtime_token_lifecycle_and_sigterm(router):
    key = keys.alive("bus-test", "rt-1")
    previous = signal.getsignal(signal.SIGTERM)
    with bus.ServiceRuntime("bus-test", "rt-1", connect=[router.endpoint]) as rt:
        assert rt.declare_alive() == key
        router.watch.wait_for(key, timeout=5)
        os.kill(os.getpid(), signal.SIGTERM)  # handled by the runtime, not by the default handler
        assert rt.wait() == "SIGTERM"
    router.watch.wait_for(key, present=False, timeout=5)
    assert signal.getsignal(signal.SIGTERM) is previous
    assert rt.session.is_closed()


def test_runtime_tick_and_request_stop_from_another_thread(router):
    ticks = []
    with bus.ServiceRuntime("bus-test", "rt-2", connect=[router.endpoint]) as rt:

        def tick():
            ticks.append(1)
            if len(ticks) == 3:
                threading.Thread(target=rt.request_stop, args=("test done",)).start()

        assert rt.wait(tick=tick, every=0.01) == "test done"
    assert len(ticks) == 3


def test_zenoh_sends_each_query_to_every_non_complete_queryable(router):
    """The premise of ReplicaShard: Zenoh itself does not load-balance queries over replicas."""
    key = keys.session("bus", "premise")
    other = bus.open_session([router.endpoint])
    try:
        other.declare_queryable(key, lambda q: q.reply(q.key_expr, b"a"), complete=False)
        b = router.session.declare_queryable(key, lambda q: q.reply(q.key_expr, b"b"), complete=False)
        # The remote declaration needs a moment to reach the router; once it has, every query gets both.
        deadline = time.monotonic() + 5.0
        answers = sorted(ask(router.session, b"?", key=key).ok)
        while answers != [b"a", b"b"] and time.monotonic() < deadline:
            time.sleep(0.05)
            answers = sorted(ask(router.session, b"?", key=key).ok)
        assert answers == [b"a", b"b"]
        assert all(sorted(ask(router.session, b"?", key=key).ok) == [b"a", b"b"] for _ in range(20))
        b.undeclare()
    finally:
        other.close()  # closes its queryable too (no undeclare first: see bus.Served.close)


def test_replica_shard_gives_each_query_exactly_one_answer(router):
    key = keys.session("bus", "sharded")
    sessions = [bus.open_session([router.endpoint]) for _ in range(2)]
    served, tokens = [], []
    try:
        for i, s in enumerate(sessions):
            name = f"s{i}"
            shard = bus.ReplicaShard(s, "bus-shard", name)
            served.append(bus.serve(s, key, lambda p, n=name: n.encode(), lambda e: b"", shard=shard))
            tokens.append(bus.declare_alive(s, "bus-shard", name))
        for srv in served:
            assert srv.shard.wait_for_members({"s0", "s1"}, timeout=5), srv.shard.members
        answers = [ask(router.session, f"q{i}".encode(), key=key).ok for i in range(100)]
        assert all(len(a) == 1 for a in answers)
        by = [a[0] for a in answers]
        assert by.count(b"s0") > 0 and by.count(b"s1") > 0
        assert served[0].served + served[1].served == 100
        assert served[0].skipped + served[1].skipped == 100
        # The owner is a function of the payload: asking the same thing again goes to the same replica.
        assert ask(router.session, b"q7", key=key).ok == answers[7]
    finally:
        for srv in served:
            srv.close()
        for token in tokens:
            token.undeclare()
        for s in sessions:
            s.close()
