"""`paas replay IN.mcap`: republish a recording into Zenoh, or re-plan its requests (`--replan`).

Republish (services/recorder/replay_core.py does the pure part): every recorded message whose key
matches `--keys` is put on its key, or on the same key of `--session NEW` (payload `session` fields
rewritten too), at its recorded pace scaled by `--rate` (`--fast`: no pauses), with
CongestionControl.BLOCK so nothing is dropped on a congested link. The session map, which the
simulator serves as a queryable (the recorder records it by querying it), is served again as a
queryable under the replayed session instead of being put, so a recorder of the replay records it
exactly once, as the original recorder did. After the last message the replay stays `--linger` s
so late queries of the map are answered and the last samples leave.

`--replan`: each recorded PlanRequest is sent to the planner (`keys.PLANNER_PLAN`, explicit
timeout) and the reply compared with the recorded one (`compare_replies`): how many differ (status,
mode, sample count, or chosen-trajectory position beyond `--tol` m) and by how much. Exit code 1 when
any differ, so it serves as a regression check after changing the planner.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from collections import Counter
from pathlib import Path

import msgspec
import zenoh

from paas import bus, cli_args
from schemas import keys
from schemas.planner import PlanReply, PlanRequest
from schemas.session import MapReply
from services.recorder.core import message_type_of
from services.recorder.replay_core import ReplanReport, compare_replies, load, retarget, schedule

log = logging.getLogger("paas.replay")


def _selector(expr: str | None):
    if not expr:
        return None
    wanted = zenoh.KeyExpr(expr)
    return lambda key: wanted.includes(zenoh.KeyExpr(key))


def replay(
    session: zenoh.Session,
    path: str | Path,
    *,
    rate: float = 1.0,
    key_expr: str | None = None,
    new_session: str | None = None,
    linger: float = 1.0,
) -> Counter[str]:
    """Republish `path` on `session`; returns the number of messages put (or served map) per key."""
    messages = [retarget(m, new_session) for m in load(path, _selector(key_expr))]
    due = schedule(messages, rate)
    counts: Counter[str] = Counter()
    publishers: dict[str, zenoh.Publisher] = {}
    served: list[zenoh.Queryable] = []
    try:
        for m in messages:  # maps are served (as the simulator does), everything else is put
            known = message_type_of(m.key)
            if known is not None and known[1] is MapReply:
                payload = m.payload
                served.append(session.declare_queryable(m.key, lambda q, p=payload: q.reply(q.key_expr, p)))
                counts[m.key] += 1
        t0 = time.perf_counter()
        for m, at in zip(messages, due, strict=True):
            known = message_type_of(m.key)
            if known is not None and known[1] is MapReply:
                continue
            pause = t0 + at - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
            pub = publishers.get(m.key)
            if pub is None:
                pub = publishers[m.key] = session.declare_publisher(
                    m.key, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE
                )
            pub.put(m.payload)
            counts[m.key] += 1
        time.sleep(linger)
    finally:
        for pub in publishers.values():
            pub.undeclare()
        for q in served:
            q.undeclare()
    return counts


def replan(session: zenoh.Session, path: str | Path, *, timeout: float = 5.0, tol_m: float = 1e-6) -> ReplanReport:
    """Send every recorded PlanRequest to the planner and compare the replies with the recorded ones."""
    requests: list[tuple[str, bytes]] = []
    recorded: dict[str, PlanReply] = {}
    req_decoder, rep_decoder = bus.decoder(PlanRequest), bus.decoder(PlanReply)
    for m in load(path):
        known = message_type_of(m.key)
        if known is None:
            continue
        if known[1] is PlanRequest:
            requests.append((req_decoder.decode(m.payload).request_id, m.payload))
        elif known[1] is PlanReply:
            reply = rep_decoder.decode(m.payload)
            recorded[reply.request_id] = reply
    report = ReplanReport(requests=len(requests), tol_m=tol_m)
    worst: list[tuple[float, str]] = []
    for request_id, payload in requests:
        old = recorded.get(request_id)
        if old is None:
            report.no_recorded_reply += 1
            continue
        try:
            (new, *_) = bus.query(session, keys.PLANNER_PLAN, payload, PlanReply, timeout=timeout)
        except bus.BusError as exc:
            report.unanswered += 1
            log.warning("request %s: %s", request_id, exc)
            continue
        diff = compare_replies(old, new)
        report.add(diff)
        if diff.differs(tol_m):
            worst.append((0.0 if math.isnan(diff.max_position_m) else diff.max_position_m, request_id))
    report.worst = [rid for _, rid in sorted(worst, reverse=True)[:5]]
    return report


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `replay`."""
    p = subparsers.add_parser("replay", help="republish a recording into Zenoh, or re-plan its requests (--replan)")
    p.add_argument("input", metavar="IN.mcap", help="recording of `paas record`")
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--rate", type=float, default=1.0, help="speed factor of the recorded timing (default 1)")
    pace.add_argument("--fast", action="store_true", help="no pauses: as fast as the bus takes them")
    p.add_argument("--keys", help="replay only keys matching this key expression")
    p.add_argument("--session", dest="new_session", help="replay under this session id (keys and payloads)")
    p.add_argument("--linger", type=float, default=1.0, help="seconds to stay after the last message (default 1)")
    p.add_argument("--replan", action="store_true", help="query the planner with every recorded request and compare")
    p.add_argument("--tol", type=float, default=1e-6, help="--replan: position tolerance, m (default 1e-6)")
    p.add_argument("--timeout", type=float, default=5.0, help="--replan: query timeout, s (default 5)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    cli_args.add_zenoh_args(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from paas.log import setup_logging

    setup_logging("warning", service="replay", instance=bus.default_instance())
    if not Path(args.input).is_file():
        print(f"paas replay: no such file {args.input}", file=sys.stderr)
        return 2
    if args.new_session is not None:
        try:
            keys.session(args.new_session)
        except ValueError as exc:
            print(f"paas replay: --session: {exc}", file=sys.stderr)
            return 2
    if not args.fast and not args.rate > 0:
        print("paas replay: --rate must be positive", file=sys.stderr)
        return 2
    with bus.open_session(args.connect or None, connect_timeout=10.0) as session:
        if args.replan:
            report = replan(session, args.input, timeout=args.timeout, tol_m=args.tol)
            print(json.dumps(msgspec.to_builtins(report)) if args.json else report.text())
            return 1 if report.differing or report.unanswered else 0
        counts = replay(
            session,
            args.input,
            rate=math.inf if args.fast else args.rate,
            key_expr=args.keys,
            new_session=args.new_session,
            linger=args.linger,
        )
    if args.json:
        print(json.dumps(dict(counts)))
    else:
        print(f"replayed {sum(counts.values())} messages on {len(counts)} keys")
        for key, n in sorted(counts.items()):
            print(f"  {key}: {n}")
    return 0
