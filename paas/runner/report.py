"""What `paas up` prints at the end: the simulator's Leaderboard scores, the recording, the restarts.

The recording is read back with the `mcap` package (services.recorder.core.read_messages, which also
reads a file cut short) and its agent commands decoded as plain msgpack maps, so the summary says how
many ticks the planner answered and how many were braking fallbacks (and why) - during an outage
these are the safe stops.
"""

from __future__ import annotations

import collections
import dataclasses
import json
from pathlib import Path

import msgspec

from schemas import keys
from schemas.session import Metrics


@dataclasses.dataclass
class RecordingSummary:
    """Messages per channel (key below the session) and the agent commands by (status, source, reason)."""

    path: Path
    channels: dict[str, int]
    commands: dict[tuple[str, str, str], int]
    command_log_times: list[tuple[int, str, str, str]]  # (log time ns, status, source, note) per agent command
    request_log_times: list[tuple[int, bool]] = dataclasses.field(default_factory=list)  # (ns, has predictions)
    frames: int = 0  # ground-truth frames of the session
    answered: int = 0  # of them answered by a command: its own, or one that announced it holds for it
    announced: int = 0  # of them answered by an announced hold (AgentCommand.hold_ticks) alone

    @property
    def planned(self) -> int:
        """Commands that came from the planner (its trajectories, its own fallbacks included)."""
        return sum(n for (_, source, _), n in self.commands.items() if source == "planner")

    @property
    def safe_stops(self) -> int:
        """The pipeline's own braking commands (no plan: planner unreachable, stale inputs, ...)."""
        return sum(n for (status, source, _), n in self.commands.items() if source != "planner" and status != "ok")


def _reason(note: str) -> str:
    """The kind of a fallback note: 'planner: NoReplyError: ...' -> 'planner: NoReplyError'."""
    parts = note.split(": ")
    return ": ".join(parts[:2]) if len(parts) > 1 else note


def read_recording(path: str | Path, session: str | None = None) -> RecordingSummary:
    """Counts of one recording (of `session` only when given)."""
    from services.recorder.core import read_messages

    prefix = keys.session_all(session)[:-3] if session else None
    channels: collections.Counter[str] = collections.Counter()
    commands: collections.Counter[tuple[str, str, str]] = collections.Counter()
    times, requests = [], []
    frame_ticks: set[int] = set()
    own_ticks: set[int] = set()
    held_ticks: set[int] = set()
    for _schema, channel, message in read_messages(path):
        topic = channel.topic
        if prefix is not None and not topic.startswith(prefix + "/"):
            continue
        short = topic.split("/", 3)[-1] if prefix is None else topic[len(prefix) + 1 :]
        channels[short] += 1
        if session and topic == keys.session_agent_trajectory(session):
            cmd = msgspec.msgpack.decode(message.data)
            status, note = str(cmd.get("status", "")), str(cmd.get("note", ""))
            reason = _reason(note) if status != "ok" else ""
            source = str(cmd.get("source", ""))
            commands[(status, source, reason)] += 1
            times.append((message.log_time, status, source, note))
            tick = int(cmd.get("tick", -1))
            own_ticks.add(tick)
            held_ticks.update(range(tick + 1, tick + 1 + int(cmd.get("hold_ticks") or 0)))
        elif session and topic == keys.session_ground_truth(session):
            frame_ticks.add(_tick_decoder.decode(message.data).tick)
        elif session and topic == keys.session_planner_request(session):
            req = msgspec.msgpack.decode(message.data)
            predicted = any(o.get("predictions") for o in req.get("obstacles") or [])
            requests.append((message.log_time, predicted))
    return RecordingSummary(
        Path(path),
        dict(channels),
        dict(commands),
        times,
        requests,
        frames=len(frame_ticks),
        answered=len(frame_ticks & (own_ticks | held_ticks)),
        announced=len((frame_ticks & held_ticks) - own_ticks),
    )


class _TickOnly(msgspec.Struct):
    tick: int = -1


_tick_decoder = msgspec.msgpack.Decoder(_TickOnly)


def format_recording(rec: RecordingSummary) -> str:
    lines = [f"recording: {rec.path} ({rec.path.stat().st_size / 1e6:.1f} MB)"]
    lines.append("  channels: " + ", ".join(f"{k} {v}" for k, v in sorted(rec.channels.items())))
    if rec.commands:
        total = sum(rec.commands.values())
        own = sum(n for (st, src, _), n in rec.commands.items() if src == "planner" and st != "ok")
        lines.append(
            f"  agent commands: {total}: {rec.planned} from the planner ({own} of them its own fallback),"
            f" {rec.safe_stops} braking safe stops by the pipeline"
        )
        if rec.frames:
            lines.append(
                f"  frames answered: {rec.answered} of {rec.frames} ({rec.announced} by the hold a plan announced)"
            )
        for (status, source, reason), n in sorted(rec.commands.items(), key=lambda kv: -kv[1]):
            if source != "planner" and status != "ok":
                lines.append(f"    {n:5d} x {reason or status}")
    return "\n".join(lines)


def command_kind(status: str, source: str, note: str) -> str:
    """'planner ok', 'planner fallback' (its own emergency stop) or 'safe stop (<why>)' by the pipeline."""
    if source == "planner":
        return f"planner {status}"
    return f"safe stop ({_reason(note) or status})"


def read_metrics(path: str | Path) -> Metrics:
    return msgspec.convert(json.loads(Path(path).read_text()), Metrics)


def format_metrics(m: Metrics) -> str:
    from services.simulator.scoring.report import format_table

    infr = ", ".join(f"{i.kind} at {i.stamp:.1f} s" for i in m.infractions) or "none"
    return (
        f"scenario {m.scenario} (seed {m.seed}, session {m.session}) {m.end}: route completion"
        f" {m.route_completion:.1f} %, infraction penalty {m.infraction_penalty:.2f}, driving score"
        f" {m.driving_score:.1f}; infractions: {infr}; {m.sim_time:.1f} s simulated in {m.wall_time:.1f} s,"
        f" {m.late_ticks} late ticks\n" + format_table([m])
    )


def format_restarts(restarts) -> str:
    """The outages: who exited when (s since start), when it ran and was healthy again."""
    if not restarts:
        return "restarts: none"
    lines = [
        "restarts (s since start):",
        f"  {'service':<14} {'exit':>6} {'down at':>8} {'healthy at':>10} {'outage':>7}",
    ]
    for r in restarts:
        healthy = f"{r.healthy_at:10.2f}" if r.healthy_at is not None else f"{'never':>10}"
        down = f"{r.down_s:6.2f}s" if r.down_s is not None else f"{'-':>7}"
        lines.append(f"  {r.id:<14} {r.returncode:>6} {r.exited_at:8.2f} {healthy} {down}")
    return "\n".join(lines)
