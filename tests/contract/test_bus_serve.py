"""paas.bus.Served's two paths against a real router: an idle service answers on the thread that took the
query from Zenoh's channel; a busy one queues (in arrival order) up to `queue_size`, then answers overloaded
at once; every query gets exactly one reply; close answers what is queued and lets later queries go.
And the client side's `FirstReplyQuerier`: the same answers and errors as `query_first`."""

from __future__ import annotations

import contextlib
import threading
import time

import pytest

from paas import bus
from schemas import keys
from tests.support.wire import GatedHandler, ask

pytestmark = [pytest.mark.contract, pytest.mark.timeout(60)]


def _until(condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return condition()


def _payloads(replies) -> list[bytes]:
    return [r.ok.payload.to_bytes() if r.ok is not None else b"ERR:" + r.err.payload.to_bytes() for r in replies]


def _serve_threads(key: str) -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith(f"serve-{key}-")]


def test_idle_service_answers_on_one_of_its_own_threads_without_queueing(router):
    key = keys.session("bus", "idle")
    seen: list[tuple[str, int]] = []
    served = None

    def handler(payload: bytes) -> bytes:
        seen.append((threading.current_thread().name, served.pending))
        return b"ok:" + payload

    served = bus.serve(router.session, key, handler, lambda e: b"err")
    try:
        assert len(_serve_threads(key)) == 2  # workers + 1: one always waits on the channel
        for i in range(5):
            assert ask(router.session, b"%d" % i, key=key).ok == [b"ok:%d" % i]
        assert served.served == 5 and served.rejected == 0 and served.pending == 0
        assert all(name.startswith(f"serve-{key}-") and pending == 0 for name, pending in seen)
    finally:
        served.close()


def test_busy_service_queues_in_arrival_order_then_answers_overloaded_at_once(router):
    key = keys.session("bus", "busy")
    slow = GatedHandler()
    order, started, release = slow.calls, slow.started, slow.release

    served = bus.serve(router.session, key, slow, lambda e: type(e).__name__.encode(), queue_size=3)
    try:
        first = router.session.get(key, payload=b"0", timeout=10)
        assert started.wait(5)
        queued = []
        for i in (1, 2, 3):
            queued.append(router.session.get(key, payload=b"%d" % i, timeout=10))
            assert _until(lambda i=i: served.pending == i)  # one at a time: the arrival order is known
        t0 = time.monotonic()
        extra = ask(router.session, b"4", key=key)
        assert extra.ok == [b"ServiceOverloadedError"] and not extra.errors
        assert time.monotonic() - t0 < 2.0 and not release.is_set()  # answered while the handler still runs
        assert order == [b"0"]
        release.set()
        assert _payloads(first) == [b"done:0"]
        assert [_payloads(q) for q in queued] == [[b"done:1"], [b"done:2"], [b"done:3"]]
        assert order == [b"0", b"1", b"2", b"3"]
        assert served.rejected == 1 and served.served == 5 and served.pending == 0
        assert ask(router.session, b"5", key=key).ok == [b"done:5"]  # idle again: answered directly
    finally:
        release.set()
        served.close()


def test_two_workers_run_two_handlers_at_once_then_queue_then_reject(router):
    key = keys.session("bus", "two-workers")
    lock, running, peak = threading.Lock(), [0], [0]
    release = threading.Event()

    def slow(payload: bytes) -> bytes:
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        release.wait(10)
        with lock:
            running[0] -= 1
        return b"done:" + payload

    served = bus.serve(router.session, key, slow, lambda e: b"overloaded", workers=2, queue_size=1)
    try:
        assert len(_serve_threads(key)) == 3
        a = router.session.get(key, payload=b"a", timeout=10)
        b = router.session.get(key, payload=b"b", timeout=10)
        assert _until(lambda: running[0] == 2)
        c = router.session.get(key, payload=b"c", timeout=10)
        assert _until(lambda: served.pending == 1)
        assert ask(router.session, b"d", key=key).ok == [b"overloaded"]
        release.set()
        assert [_payloads(x) for x in (a, b, c)] == [[b"done:a"], [b"done:b"], [b"done:c"]]
        assert peak[0] == 2 and served.rejected == 1
    finally:
        release.set()
        served.close()


def test_a_burst_gets_exactly_one_reply_per_query_and_the_service_keeps_serving(router):
    key = keys.session("bus", "burst")

    def slow(payload: bytes) -> bytes:
        time.sleep(0.02)
        return b"done:" + payload

    served = bus.serve(router.session, key, slow, lambda e: b"overloaded", queue_size=4)
    try:
        streams = [router.session.get(key, payload=b"%d" % i, timeout=10) for i in range(30)]
        replies = [_payloads(s) for s in streams]
        assert all(len(r) == 1 for r in replies), replies
        done = [r[0] for r in replies if r[0].startswith(b"done:")]
        overloaded = [r[0] for r in replies if r[0] == b"overloaded"]
        assert len(done) + len(overloaded) == 30
        assert len(overloaded) >= 10  # 20 ms each: the burst arrives long before 5 of them are done
        assert served.rejected == len(overloaded) and served.served == 30
        assert ask(router.session, b"after", key=key).ok == [b"done:after"]
    finally:
        served.close()


def test_close_answers_the_queued_queries_lets_later_ones_go_and_ends_the_threads(router):
    key = keys.session("bus", "closing")
    slow = GatedHandler()
    started, release = slow.started, slow.release
    served = bus.serve(router.session, key, slow, lambda e: b"overloaded")
    closer = threading.Thread(target=served.close, kwargs={"undeclare": True})
    try:
        first = router.session.get(key, payload=b"1", timeout=10)
        assert started.wait(5)
        second = router.session.get(key, payload=b"2", timeout=10)
        assert _until(lambda: served.pending == 1)
        closer.start()
        time.sleep(0.1)
        assert closer.is_alive()  # waits for the running and the queued query
        release.set()
        assert _payloads(first) == [b"done:1"] and _payloads(second) == [b"done:2"]
        closer.join(10)
        assert not closer.is_alive()
        assert _until(lambda: not _serve_threads(key))  # the channel closed with the queryable
        t0 = time.monotonic()
        assert bus.query_raw(router.session, key, b"3", timeout=5) == []  # nothing serves it any more
        assert time.monotonic() - t0 < 2.0
    finally:
        release.set()
        if closer.is_alive() or not closer.ident:
            served.close()


def test_first_reply_querier_answers_like_query_first(router):
    key = keys.session("bus", "querier")
    held: list = []
    slow = router.session.declare_queryable(key, held.append, complete=False)  # holds every query, no reply
    served = bus.serve(router.session, key, lambda p: b"fast:" + p, lambda e: b"")
    querier = bus.FirstReplyQuerier(router.session, key, timeout=5.0)
    try:
        for i in range(3):
            t0 = time.perf_counter()
            assert querier.ask(b"%d" % i) == b"fast:%d" % i
            assert time.perf_counter() - t0 < 1.0  # not waiting for the held query's end
        nobody = bus.FirstReplyQuerier(router.session, keys.session("bus", "nobody-q"), timeout=5.0)
        t0 = time.perf_counter()
        with pytest.raises(bus.NoReplyError):
            nobody.ask(b"")
        assert time.perf_counter() - t0 < 1.0
        nobody.undeclare()
        mute_key = keys.session("bus", "mute-q")
        mute = router.session.declare_queryable(mute_key, held.append, complete=False)
        muted = bus.FirstReplyQuerier(router.session, mute_key, timeout=0.3)
        try:
            with pytest.raises(bus.QueryTimeoutError):
                muted.ask(b"")
        finally:
            muted.undeclare()
            mute.undeclare()
        err_key = keys.session("bus", "err-q")
        failing = router.session.declare_queryable(err_key, lambda q: q.reply_err(b"no"), complete=False)
        erring = bus.FirstReplyQuerier(router.session, err_key, timeout=5.0)
        try:
            with pytest.raises(bus.QueryFailedError):  # only an error reply came back
                erring.ask(b"")
        finally:
            erring.undeclare()
            failing.undeclare()
    finally:
        for q in held:
            with contextlib.suppress(Exception):
                q.drop()
        querier.undeclare()
        served.close()
        slow.undeclare()
