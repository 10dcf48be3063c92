"""A prediction service on Town01 over real Zenoh, for contract tests: router, map queryable, the service process,
and a subscriber collecting its PredictionSets (raw bytes, for plain msgpack)."""

from __future__ import annotations

import contextlib
import queue
from collections.abc import Iterator

from paas import bus
from paas.launcher import ServiceProcess, paas_command, running_services
from paas.maps.towns import town_path
from schemas import keys
from schemas.session import MapReply


@contextlib.contextmanager
def prediction_on_town01(sid: str, instance: str) -> Iterator[tuple[object, queue.Queue]]:
    """(the test's Zenoh session, the queue of published prediction payloads) with the service alive."""
    with running_services(planners=0) as stack:
        s = stack.session
        map_reply = bus.encode(MapReply(town="Town01", xodr=town_path("Town01").read_text()))
        served = bus.serve(s, keys.session_map(sid), lambda _p: map_reply, lambda e: map_reply)
        got: queue.Queue = queue.Queue()
        sub = s.declare_subscriber(keys.session_predictions(sid), lambda sample: got.put(sample.payload.to_bytes()))
        proc = ServiceProcess(
            "prediction",
            paas_command("prediction", "--session", sid, "--connect", stack.endpoint, "--instance", instance),
        )
        try:
            stack.watch.wait_for(keys.alive("prediction", instance), timeout=30.0, proc=proc)
            yield s, got
        finally:
            proc.stop()
            sub.undeclare()
            served.close(undeclare=True)
