"""Ask a running PaaS planner for a trajectory using nothing but `zenoh` and `msgpack`.

This shows the wire contract is all a client needs: no PaaS package is imported.

    paas router &  paas planner &
    python examples/plan_client.py [--connect tcp/127.0.0.1:7447]

Scene: a straight 100 m reference path along y = 0, a 7 m wide road, the ego at
x = 5 m doing 8 m/s, one parked car at the right kerb 30 m ahead.
"""

from __future__ import annotations

import argparse
import json
import sys

import msgpack
import zenoh

PLAN_KEY = "paas/planner/plan"  # mirrors schemas.keys.PLANNER_PLAN (tests/unit/test_keys.py asserts it)


def build_request() -> dict:
    """A PlanRequest (wire contract v1) as a plain dict."""
    xs = [float(i) for i in range(100)]
    return {
        "version": 1,
        "request_id": "example-1",
        "stamp": 0.0,
        "ego": {"x": 5.0, "y": 0.0, "yaw": 0.0, "v": 8.0},
        "reference_path": {"x": xs, "y": [0.0] * len(xs)},
        "road": {"left": 3.5, "right": -3.5},
        "desired_speed": 10.0,
        "obstacles": [
            {"id": "parked-1", "kind": "vehicle", "x": 35.0, "y": -2.6, "yaw": 0.0, "v": 0.0},
        ],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-e", "--connect", action="append", metavar="ENDPOINT", help="router endpoint")
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the reply")
    args = parser.parse_args(argv)

    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("connect/endpoints", json.dumps(args.connect or ["tcp/127.0.0.1:7447"]))

    with zenoh.open(config) as session:
        payload = msgpack.packb(build_request())
        replies = list(session.get(PLAN_KEY, payload=payload, timeout=args.timeout))
    answers = [r.ok for r in replies if r.ok is not None]
    if not answers:
        why = replies[0].err.payload.to_string() if replies else "no planner is running"
        print(f"no reply: {why}", file=sys.stderr)
        return 1

    reply = msgpack.unpackb(answers[0].payload.to_bytes())
    print(f"served by: {reply.get('served_by')}")
    print(f"status:    {reply['status']}")
    print(f"mode:      {reply.get('mode')}")
    if reply.get("error"):
        print(f"error:     {reply['error']['code']}: {reply['error']['message']}")
    traj = reply.get("trajectory")
    if traj:
        t, x, y, v = traj["t"], traj["x"], traj["y"], traj["v"]
        print(f"trajectory: {len(t)} points over {t[-1]:.1f} s")
        print(f"  start  x={x[0]:7.2f} y={y[0]:6.2f} v={v[0]:5.2f}")
        print(f"  end    x={x[-1]:7.2f} y={y[-1]:6.2f} v={v[-1]:5.2f}")
        print(f"  min/max y: {min(y):.2f} / {max(y):.2f} m, max v {max(v):.2f} m/s")
    stats = reply.get("stats", {})
    print(
        f"candidates: {stats.get('candidates')} (feasible {stats.get('feasible')}), "
        f"compute {stats.get('compute_ms', 0.0):.1f} ms"
    )
    return 0 if reply["status"] != "error" else 2


if __name__ == "__main__":
    sys.exit(main())
