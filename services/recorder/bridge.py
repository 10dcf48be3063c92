"""`paas foxglove`: watch a running session live in the Foxglove app (its WebSocket protocol, foxglove-sdk).

A Zenoh client subscribes to every session key (or one session's, `--session`), hands each sample
to a worker thread (bounded queue; a full queue drops the sample and counts it, so a slow viewer
never slows the bus), which converts it with the same `SessionScene` + `FoxgloveScene` as
`paas export foxglove` and logs it to a foxglove-sdk WebSocket server (127.0.0.1:8765 by default;
open Foxglove, "Open connection", ws://127.0.0.1:8765). Same channels as the export: /map, /route,
/actors, /traffic_lights, /predictions, /reference_path, /planner/candidates, /planner/trajectory,
/tf. Without `--session` it follows the newest session: it switches when another session publishes
while the followed one has been silent for `switch_after_s`. The map (a queryable of the simulator)
is queried once per followed session on a worker thread; the map and route are logged again
whenever a client subscribes to them, so a viewer that connects late still sees the road.
Liveliness token `keys.alive("foxglove", instance)`.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import queue
import threading
import time
from dataclasses import field
from typing import Literal

import foxglove
import zenoh

from paas import bus, cli_args
from paas.config import about, at_least, each, instance_of, positive
from paas.log import LogLevel, setup_logging
from schemas import keys
from schemas.session import MapRequest
from services.recorder.core import session_id_of
from services.recorder.foxglove_scene import TOPICS, FoxgloveScene
from services.recorder.scene import Layer, SessionScene, local_candidates

SERVICE = "foxglove"
STATIC_LAYERS = ("map", "route")
log = logging.getLogger("paas.foxglove")


@dataclasses.dataclass(frozen=True, kw_only=True)
class BridgeConfig:
    """Serve the scene of a running session to Foxglove over WebSocket."""

    host: str = field(default="127.0.0.1", metadata=about("address the WebSocket server binds"))
    port: int = field(default=8765, metadata=about("WebSocket port (0: any free port)", at_least(0)))
    session: str = field(default="", metadata=about("session id to show (empty: follow the newest)"))
    candidates: Literal["replan", "recorded"] = field(
        default="replan", metadata=about("replan: recompute each request's candidates with the local planner core")
    )
    switch_after_s: float = field(
        default=2.0, metadata=about("follow another session once the shown one is silent this long, s", positive)
    )
    queue_size: int = field(default=2048, metadata=about("samples waiting for conversion at most", at_least(1)))
    connect: list[str] = field(
        default_factory=list,
        metadata=about(
            f"router endpoints (empty: ${bus.CONNECT_ENV} or {bus.DEFAULT_CONNECT})", each(bus.check_endpoint)
        ),
    )
    instance: str = field(default_factory=bus.default_instance, metadata=about("instance id", instance_of(SERVICE)))
    connect_timeout: float = field(default=10.0, metadata=about("seconds to keep retrying the router", at_least(0.0)))
    map_timeout_s: float = field(default=5.0, metadata=about("timeout of the map query, s", positive))
    log_level: LogLevel = field(default="info", metadata=about("log level"))


class Bridge:
    """Samples in (any thread), Foxglove messages out (its own worker thread)."""

    def __init__(self, config: BridgeConfig, context: foxglove.Context, session: zenoh.Session) -> None:
        self.config = config
        self.fox = FoxgloveScene(context)
        self.dropped = 0
        self.converted = 0
        self._zenoh = session
        self._queue: queue.Queue[tuple[str, bytes, int] | None] = queue.Queue(config.queue_size)
        self._candidates = local_candidates() if config.candidates == "replan" else None
        self._scene: SessionScene | None = None
        self._sid: str | None = None
        self._last_ns = 0
        self._static: dict[str, Layer] = {}
        self._relog = threading.Event()
        self._worker = threading.Thread(target=self._run, name="foxglove-bridge", daemon=True)
        self._worker.start()

    def on_sample(self, sample: zenoh.Sample) -> None:
        self.put(str(sample.key_expr), sample.payload.to_bytes(), time.time_ns())

    def put(self, key: str, payload: bytes, stamp_ns: int) -> None:
        try:
            self._queue.put_nowait((key, payload, stamp_ns))
        except queue.Full:
            self.dropped += 1
            if self.dropped & (self.dropped - 1) == 0:
                log.warning("viewer conversion behind: %d samples dropped", self.dropped)

    def relog_static(self) -> None:
        """Log the map and route again (a client just subscribed to them)."""
        self._relog.set()
        self.put("", b"", 0)  # wake the worker

    def close(self) -> None:
        self._queue.put(None)
        self._worker.join(timeout=5.0)
        self.fox.close()

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            if self._relog.is_set():
                self._relog.clear()
                now = time.time_ns()
                for layer in self._static.values():
                    self.fox.log(dataclasses.replace(layer, stamp_ns=now))
            key, payload, stamp_ns = item
            if key:
                try:
                    self._handle(key, payload, stamp_ns)
                except Exception:
                    log.exception("could not convert a sample on %s", key)

    def _handle(self, key: str, payload: bytes, stamp_ns: int) -> None:
        sid = session_id_of(key)
        if sid is None or (self.config.session and sid != self.config.session):
            return
        if sid != self._sid:
            if self._sid is not None and stamp_ns - self._last_ns < self.config.switch_after_s * 1e9:
                return  # the followed session is still running
            log.info("showing session %s", sid)
            self._sid, self._scene, self._static = sid, SessionScene(candidates=self._candidates), {}
            threading.Thread(target=self._fetch_map, args=(sid,), name=f"map-{sid}", daemon=True).start()
        self._last_ns = stamp_ns
        assert self._scene is not None
        items = self._scene.feed(key, payload, stamp_ns)
        for item in items:
            if isinstance(item, Layer) and item.name in STATIC_LAYERS:
                self._static[item.name] = item
        self.fox.log_all(items)
        self.converted += 1

    def _fetch_map(self, sid: str) -> None:
        key = keys.session_map(sid)
        try:
            replies = bus.query_raw(self._zenoh, key, MapRequest(), timeout=self.config.map_timeout_s)
        except Exception as exc:
            log.warning("could not query the map of session %s: %s", sid, exc)
            return
        good = [r for r in replies if r.ok]
        if good:
            self.put(key, good[0].payload, time.time_ns())
        else:
            log.warning("session %s: no map reply on %s", sid, key)


class _Listener(foxglove.ServerListener):
    def __init__(self, bridge: list[Bridge]) -> None:
        self._bridge = bridge

    def on_subscribe(self, client: foxglove.websocket.Client, channel: foxglove.websocket.ChannelView) -> None:
        if self._bridge and channel.topic in {TOPICS[name] for name in STATIC_LAYERS}:
            self._bridge[0].relog_static()


def main(config: BridgeConfig) -> int:
    """Serve until SIGTERM / SIGINT; returns the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    context = foxglove.Context()
    holder: list[Bridge] = []
    server = foxglove.start_server(
        name="paas", host=config.host, port=config.port, context=context, server_listener=_Listener(holder)
    )
    try:
        with bus.ServiceRuntime(
            SERVICE, config.instance, connect=config.connect or None, connect_timeout=config.connect_timeout
        ) as rt:
            bridge = Bridge(config, context, rt.session)
            holder.append(bridge)
            selector = keys.session_all(config.session) if config.session else keys.SESSION_ALL
            subscriber = rt.session.declare_subscriber(selector, bridge.on_sample)
            rt.declare_alive()
            log.info("serving %s on ws://%s:%d", selector, config.host, server.port)
            try:
                reason = rt.wait()
            finally:
                subscriber.undeclare()
                bridge.close()
            log.info(
                "stopped (%s): %d samples converted, %d dropped; %s",
                reason,
                bridge.converted,
                bridge.dropped,
                ", ".join(f"{t} {n}" for t, n in sorted(bridge.fox.counts.items())),
            )
    finally:
        server.stop()
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `foxglove`."""
    p = subparsers.add_parser("foxglove", help="watch a running session live in Foxglove (WebSocket)")
    p.add_argument("--host", help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, help="WebSocket port (default 8765)")
    p.add_argument("--session", help="session id to show (default: follow the newest)")
    p.add_argument("--candidates", choices=("replan", "recorded"), help="candidate source (default replan)")
    cli_args.add_service_args(p, SERVICE)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    return cli_args.run_service(args, SERVICE, BridgeConfig, main, "host", "port", "session", "candidates")
