"""`paas replay` with real processes: a closed-loop scenario recorded by `paas record`, replayed into
another recorder (identical counts per channel, original timing scaled by --rate), and re-planned
against a running planner (0 replies differ on an unchanged planner; a tampered recording is caught)."""

from __future__ import annotations

import json
import subprocess
import uuid
from collections import Counter
from pathlib import Path

import msgspec
import pytest

from paas import bus
from paas.maps.towns import maps_dir
from schemas import keys
from schemas.planner import PlanReply
from schemas.session import GroundTruth, Tick
from services.recorder.core import McapRecorder, message_type_of, read_messages
from services.simulator.evaluation import resolve, run_on_bus
from tests.support.processes import REPO, Router, ServiceProcess, ServiceSet, paas_command

pytestmark = [
    pytest.mark.contract,
    pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}"),
]

SCENARIO = "static_obstacle"


def recorded_scenario(router: Router, cache_dir: Path) -> Path:
    """`SCENARIO` (seed 1) run closed loop over Zenoh and recorded by a `paas record` process (once per run)."""
    out = cache_dir / f"recorded-{SCENARIO}.mcap"
    if not out.exists():
        ((path, scenario),) = resolve([SCENARIO])
        partial = out.with_suffix(".partial.mcap")
        m = run_on_bus(router.endpoint, path, scenario, 1, "planner", timeout=180.0, record=(partial, router.watch))
        assert m.end == "completed", m
        partial.rename(out)
    return out


@pytest.fixture(scope="module")
def recording(router: Router, planner: ServiceProcess, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return recorded_scenario(router, tmp_path_factory.getbasetemp())


def suffix_counts(path: Path) -> Counter[str]:
    """Messages per channel, keyed by the part below the session id."""
    return Counter(channel.topic.split("/", 3)[-1] for _, channel, _ in read_messages(path))


def _record(services: ServiceSet, router: Router, out: Path, sid: str) -> ServiceProcess:
    instance = f"rec-{sid}"
    proc = services.spawn(
        instance,
        "record",
        str(out),
        "--keys",
        keys.session_all(sid),
        "--connect",
        router.endpoint,
        "--instance",
        instance,
    )
    router.watch.wait_for(keys.alive("recorder", instance), timeout=20.0, proc=proc)
    return proc


def _replay(router: Router, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    argv = paas_command("replay", *args, "--connect", router.endpoint)
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, cwd=REPO)


@pytest.mark.timeout(180)
def test_replay_into_a_recorder_gives_identical_counts_per_channel(
    recording: Path, router: Router, services: ServiceSet, tmp_path: Path
) -> None:
    original = suffix_counts(recording)
    assert original["ground_truth"] > 100 and original["planner/reply"] > 50 and original["map"] == 1
    sid = f"replayed-{uuid.uuid4().hex[:6]}"
    out = tmp_path / "replayed.mcap"
    rec = _record(services, router, out, sid)
    done = _replay(router, str(recording), "--fast", "--session", sid, "--json")
    assert done.returncode == 0, done.stderr[-3000:]
    assert rec.terminate() == 0, rec.log()
    assert sum(json.loads(done.stdout).values()) == sum(original.values())
    assert suffix_counts(out) == original

    def truths(path: Path) -> list[GroundTruth]:
        return [
            msgspec.msgpack.decode(m.data, type=GroundTruth) for _, c, m in read_messages(path) if _is(c, GroundTruth)
        ]

    before, after = truths(recording), truths(out)
    assert all(gt.session == sid for gt in after)  # payloads moved to the new session too
    assert [msgspec.structs.replace(gt, session=sid) for gt in before] == after  # same content, same order


@pytest.mark.timeout(120)
def test_replay_keeps_the_recorded_timing_scaled_by_rate(
    recording: Path, router: Router, services: ServiceSet, tmp_path: Path
) -> None:
    clock = [m.log_time for _, c, m in read_messages(recording) if _is(c, Tick)]
    span = (clock[-1] - clock[0]) / 1e9
    assert span > 2.0
    sid = f"paced-{uuid.uuid4().hex[:6]}"
    out = tmp_path / "paced.mcap"
    rec = _record(services, router, out, sid)
    only_clock = keys.session_clock(next(iter(_sessions(recording))))
    done = _replay(router, str(recording), "--rate", "4", "--keys", only_clock, "--session", sid, "--linger", "0.5")
    assert done.returncode == 0, done.stderr[-3000:]
    assert rec.terminate() == 0
    replayed = [m.log_time for _, c, m in read_messages(out)]
    assert len(replayed) == len(clock)
    replayed_span = (replayed[-1] - replayed[0]) / 1e9
    assert replayed_span == pytest.approx(span / 4, rel=0.2, abs=0.2), (replayed_span, span)


def _is(channel, message_type: type) -> bool:
    known = message_type_of(channel.topic)
    return known is not None and known[1] is message_type


def _sessions(path: Path) -> set[str]:
    from services.recorder.core import session_id_of

    return {sid for _, c, _ in read_messages(path) if (sid := session_id_of(c.topic))}


@pytest.mark.timeout(120)
def test_replan_against_the_unchanged_planner_reports_no_difference(recording: Path, router: Router) -> None:
    requests = suffix_counts(recording)["planner/request"]
    done = _replay(router, str(recording), "--replan", "--json")
    assert done.returncode == 0, done.stdout + done.stderr[-3000:]
    report = json.loads(done.stdout)
    replies = suffix_counts(recording)["planner/reply"]
    assert report["requests"] == requests, report
    assert report["unanswered"] == 0 and report["replied"] == replies > 100, report  # every recorded pair re-planned
    assert report["no_recorded_reply"] == requests - replies <= 1, report  # the run may end between the two
    assert report["differing"] == 0 and report["max_position_m"] == 0.0, report


@pytest.mark.timeout(120)
def test_replan_finds_replies_that_differ(recording: Path, router: Router, tmp_path: Path) -> None:
    """A recording whose replies 3, 10 and 20 were moved 0.5 m sideways: exactly those three differ."""
    tampered = tmp_path / "tampered.mcap"
    n = 0
    with McapRecorder(tampered) as rec:
        for _, channel, message in read_messages(recording):
            data = message.data
            known = message_type_of(channel.topic)
            if known is not None and known[1] is PlanReply:
                if n in (3, 10, 20):
                    reply = msgspec.msgpack.decode(data, type=PlanReply)
                    assert reply.trajectory is not None
                    reply.trajectory.y = [y + 0.5 for y in reply.trajectory.y]
                    data = bus.encode(reply)
                n += 1
            rec.write(channel.topic, data, message.log_time)
    done = _replay(router, str(tampered), "--replan", "--json", "--tol", "0.01")
    assert done.returncode == 1, done.stdout + done.stderr[-3000:]
    report = json.loads(done.stdout)
    assert report["differing"] == 3 and report["max_position_m"] == pytest.approx(0.5, abs=1e-6)
