"""The recorder service: subscribe to a key expression and write every sample to an MCAP file.

A client session (paas.bus.ServiceRuntime) subscribes to `config.keys` (default everything under
keys.ROOT) and hands each sample's bytes, as received, to `McapRecorder` (services/recorder/core.py).
Loss control is the publishers' business (CongestionControl.BLOCK); the subscriber records what comes.
The liveliness token `keys.alive("recorder", instance)` is declared once the subscriber is. SIGTERM /
SIGINT stop it: the subscriber goes, the file is finalised (summary, footer), counts are logged.

The session map is served as a queryable, not published, so a recording would lack it: with
`fetch_maps` (default) the first sample of a session id makes the recorder query that session's
`keys.session_map(sid)` once (on a worker thread, never in the subscriber callback) and record the
MapReply on that key, so exports and renders of the file need nothing else.
"""

from __future__ import annotations

import logging
import threading
import time

import zenoh

from paas import bus
from paas.log import setup_logging
from schemas import keys
from schemas.session import MapRequest
from services.recorder.config import SERVICE, RecorderConfig
from services.recorder.core import McapRecorder, session_id_of

log = logging.getLogger("paas.recorder")


def main(config: RecorderConfig) -> int:
    """Record until SIGTERM / SIGINT; returns the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    recorder = McapRecorder(
        config.output,
        chunk_size=config.chunk_size,
        flush_period=config.flush_period_s,
        compression=config.compression,
    )
    errors = 0
    sessions: set[str] = set()
    sessions_lock = threading.Lock()
    wanted = zenoh.KeyExpr(config.keys)
    runtime: list[bus.ServiceRuntime] = []

    def fetch_map(sid: str) -> None:
        key = keys.session_map(sid)
        try:
            replies = bus.query_raw(runtime[0].session, key, MapRequest(), timeout=config.map_timeout_s)
        except Exception as exc:
            log.warning("could not query the map of session %s: %s", sid, exc)
            return
        good = [r for r in replies if r.ok]
        if good:
            recorder.write(key, good[0].payload, time.time_ns())
        else:
            log.warning("session %s: no map reply on %s", sid, key)

    def on_sample(sample: zenoh.Sample) -> None:
        nonlocal errors
        key = str(sample.key_expr)
        try:
            recorder.write(key, sample.payload.to_bytes(), time.time_ns())
            sid = session_id_of(key)
            if config.fetch_maps and sid is not None and sid not in sessions:
                with sessions_lock:
                    first = sid not in sessions
                    sessions.add(sid)
                if first and wanted.intersects(zenoh.KeyExpr(keys.session_map(sid))):
                    threading.Thread(target=fetch_map, args=(sid,), name=f"map-{sid}", daemon=True).start()
        except Exception:
            errors += 1
            if errors & (errors - 1) == 0:
                log.exception("could not record a sample on %s (#%d)", sample.key_expr, errors)

    try:
        with bus.ServiceRuntime(
            SERVICE, config.instance, connect=config.connect or None, connect_timeout=config.connect_timeout
        ) as rt:
            runtime.append(rt)
            subscriber = rt.session.declare_subscriber(config.keys, on_sample)
            rt.declare_alive()
            log.info("recording %s into %s", config.keys, config.output)
            try:
                reason = rt.wait(tick=recorder.poll, every=min(config.flush_period_s, 1.0) / 2)
            finally:
                subscriber.undeclare()
                recorder.close()
            log.info("stopped (%s)", reason)
    finally:
        recorder.close()
        _log_counts(recorder, config.output, errors)
    return 0


def _log_counts(recorder: McapRecorder, output: str, errors: int) -> None:
    total = sum(recorder.counts.values())
    log.info("wrote %d messages on %d channels to %s", total, len(recorder.counts), output)
    for key, count in sorted(recorder.counts.items()):
        log.info("  %s: %d", key, count)
    if recorder.dropped or errors:
        log.warning("%d samples arrived after close, %d could not be recorded", recorder.dropped, errors)
