"""The planner service: a thin Zenoh adapter around services.planner.core.

One queryable on `keys.PLANNER_PLAN`, declared identically and not `complete` by
every replica. Zenoh delivers each query to all of them, so they share the work
with `paas.bus.ReplicaShard`: exactly one replica (chosen by hashing over the live
replicas' liveliness tokens) answers each query. Payload bytes go to
`handle_plan_bytes` and its bytes come back as the reply, on the query's key.
A liveliness token `keys.alive("planner", instance)` announces readiness.
"""

from __future__ import annotations

import logging

from paas import bus
from paas.log import setup_logging
from schemas import keys
from schemas.common import ErrorInfo
from schemas.planner import PlanReply
from services.planner.config import SERVICE, PlannerServiceConfig

log = logging.getLogger("paas.planner")


def internal_error_reply(exc: BaseException, served_by: str) -> bytes:
    """The reply sent when the adapter itself fails (the core never raises) or is overloaded."""
    code = "internal_error"
    message = f"planner service: {type(exc).__name__}: {exc}"
    return bus.encode(PlanReply(status="error", error=ErrorInfo(code=code, message=message), served_by=served_by))


def main(config: PlannerServiceConfig) -> int:
    """Serve plan queries until SIGTERM / SIGINT; returns the exit code (0 on a clean stop)."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    from services.planner.core.api import handle_plan_bytes
    from services.planner.core.planner import Planner
    from services.planner.memory import tune_allocator

    tune_allocator()  # keep the hot path's temporaries on the heap (see services/planner/memory.py)

    planner = Planner()
    instance = config.instance

    def handle(payload: bytes) -> bytes:
        return handle_plan_bytes(payload, planner, served_by=instance)

    def on_error(exc: BaseException) -> bytes:
        return internal_error_reply(exc, instance)

    runtime = bus.ServiceRuntime(
        SERVICE, instance, connect=config.connect or None, connect_timeout=config.connect_timeout
    )
    with runtime as rt:
        served = rt.serve(keys.PLANNER_PLAN, handle, on_error, replicated=True, queue_size=config.queue_size)
        token = rt.declare_alive()
        log.info("serving %s, alive at %s", keys.PLANNER_PLAN, token)
        last = [0]

        def report() -> None:
            if served.served != last[0]:
                log.info(
                    "served %d requests (+%d), handler errors %d, rejected %d, queued %d; replicas %s",
                    served.served,
                    served.served - last[0],
                    served.handler_errors,
                    served.rejected,
                    served.pending,
                    ",".join(served.shard.members) if served.shard else "-",
                )
                last[0] = served.served

        reason = rt.wait(tick=report, every=config.stats_interval)
        log.info("stopping (%s) after %d requests", reason, served.served)
    return 0
