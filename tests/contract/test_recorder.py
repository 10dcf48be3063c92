"""`paas record` as a real process on a real router: exact counts after SIGTERM, complete chunks after SIGKILL."""

from __future__ import annotations

import signal
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import msgpack
import pytest
from mcap.reader import make_reader

from paas import bus
from paas.launcher import Stack, running_services
from schemas import keys
from schemas.jsonschema_export import MESSAGES, render
from schemas.session import EgoTruth, GroundTruth, MapReply, Metrics, Tick
from services.recorder.core import read_messages
from tests.support.processes import REPO, ServiceProcess, paas_command

pytestmark = pytest.mark.contract

N = 40


@pytest.fixture(scope="module")
def stack() -> Iterator[Stack]:
    with running_services(planners=0) as s:
        yield s


def _start_recorder(stack: Stack, out: Path, instance: str, *args: str) -> ServiceProcess:
    argv = paas_command("record", str(out), "--connect", stack.endpoint, "--instance", instance, *args)
    proc = ServiceProcess(f"recorder-{instance}", argv, cwd=REPO)
    try:
        stack.watch.wait_for(keys.alive("recorder", instance), timeout=15, proc=proc)
    except BaseException:
        proc.stop()
        raise
    return proc


def _publish(stack: Stack, sid: str, ticks: range) -> dict[str, str]:
    """Tick, GroundTruth and Metrics for each tick on three session keys (BLOCK); key -> schema name."""
    ego = EgoTruth(x=0.0, y=0.0, yaw=0.0, v=1.0)
    for i in ticks:
        stamp = i * 0.05
        bus.publish(stack.session, keys.session_clock(sid), Tick(session=sid, tick=i, stamp=stamp), block=True)
        gt = GroundTruth(session=sid, tick=i, stamp=stamp, ego=ego)
        bus.publish(stack.session, keys.session_ground_truth(sid), gt, block=True)
        metrics = Metrics(session=sid, scenario="rec", seed=i, stamp=stamp)
        bus.publish(stack.session, keys.session_metrics(sid), metrics, block=True)
    return {
        keys.session_clock(sid): "session_tick",
        keys.session_ground_truth(sid): "session_ground_truth",
        keys.session_metrics(sid): "session_metrics",
    }


def _wait_for_messages(path: Path, count: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and sum(1 for _ in read_messages(path)) >= count:
            return
        time.sleep(0.05)
    raise TimeoutError(f"{path} did not hold {count} messages within {timeout} s")


def test_sigterm_finalises_file_with_exact_counts(stack: Stack, tmp_path: Path) -> None:
    out = tmp_path / "term.mcap"
    proc = _start_recorder(stack, out, "rec-term", "--flush-period", "60")  # nothing flushed before SIGTERM
    try:
        topics = _publish(stack, "rec-term", range(N))
        time.sleep(2.0)  # loopback delivery to the recorder (there is no receipt to wait on; generous for loaded CI)
        proc.proc.send_signal(signal.SIGTERM)
        assert proc.proc.wait(timeout=10) == 0, proc.log()
        log = proc.log()
    finally:
        proc.stop()
        proc.cleanup()
    assert "Traceback" not in log
    assert f"wrote {3 * N} messages on 3 channels" in log, log

    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = list(reader.iter_messages(log_time_order=False))
    assert summary is not None and summary.statistics is not None  # finalised: summary and footer
    assert summary.statistics.message_count == 3 * N
    counts = Counter(channel.topic for _, channel, _ in messages)
    assert counts == dict.fromkeys(topics, N)
    ticks: dict[str, list[int]] = {t: [] for t in topics}
    for schema, channel, message in messages:
        assert channel.message_encoding == "msgpack"
        assert schema is not None and schema.encoding == "jsonschema" and schema.name == topics[channel.topic]
        assert schema.data.decode() == render(schema.name, MESSAGES[schema.name])
        payload = msgpack.unpackb(message.data)
        assert message.publish_time == round(payload["stamp"] * 1e9)
        ticks[channel.topic].append(payload.get("tick", payload.get("seed")))
    assert all(v == list(range(N)) for v in ticks.values())


def test_sigkill_keeps_complete_chunks(stack: Stack, tmp_path: Path) -> None:
    out = tmp_path / "kill.mcap"
    proc = _start_recorder(stack, out, "rec-kill", "--flush-period", "0.2")
    try:
        topics = _publish(stack, "rec-kill", range(N))
        _wait_for_messages(out, 3 * N)  # a periodic flush wrote them as complete chunks
        _publish(stack, "rec-kill", range(N, N + 10))  # in the open chunk, or not, when the kill lands
        proc.proc.send_signal(signal.SIGKILL)
        assert proc.proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        proc.stop()
        proc.cleanup()

    per_topic: dict[str, list[int]] = {t: [] for t in topics}
    for schema, channel, message in read_messages(out):
        assert schema is not None and schema.name == topics[channel.topic]
        payload = msgpack.unpackb(message.data)
        per_topic[channel.topic].append(payload.get("tick", payload.get("seed")))
    for got in per_topic.values():
        assert got[:N] == list(range(N))  # every flushed message survived
        assert got == list(range(len(got)))  # and nothing after them is torn or out of order


def test_records_the_session_map_once(stack: Stack, tmp_path: Path) -> None:
    """The map is a queryable (not published): the recorder queries it once per session and records it."""
    sid = "rec-map"
    reply = bus.encode(MapReply(town="TownX", xodr="<OpenDRIVE/>"))
    queryable = stack.session.declare_queryable(keys.session_map(sid), lambda q: q.reply(q.key_expr, reply))
    out = tmp_path / "map.mcap"
    proc = _start_recorder(stack, out, "rec-map")
    try:
        _publish(stack, sid, range(5))
        _wait_for_messages(out, 3 * 5 + 1)
        assert proc.terminate() == 0, proc.log()
    finally:
        queryable.undeclare()
        proc.stop()
        proc.cleanup()
    maps = [(c.topic, s.name, m.data) for s, c, m in read_messages(out) if c.topic == keys.session_map(sid)]
    assert maps == [(keys.session_map(sid), "session_map_reply", reply)]


@pytest.mark.timeout(120)
def test_no_message_lost_under_the_realistic_load_mix(tmp_path: Path) -> None:
    """`paas bench recorder` for 5 s: LiDAR 0.8 MB and camera 0.7 MB at 10 Hz, 2,000 small messages/s."""
    from services.recorder.load_bench import run

    result = run(5.0, out=tmp_path / "load.mcap")
    assert result["recorder_exit"] == 0, result["recorder_log_tail"]
    for name, stream in result["streams"].items():
        assert stream["published"] == round(stream["rate_hz"] * 5.0), name
        assert (stream["recorded"], stream["lost"], stream["duplicates"]) == (stream["published"], 0, 0), name
    assert result["file_bytes"] > 5 * (8 + 7) * 1e5  # the payloads are random bytes: no compression hides them
