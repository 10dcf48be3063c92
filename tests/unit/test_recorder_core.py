"""McapRecorder without Zenoh: channels, encodings, schemas, publish time, crash-truncated files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import msgpack
import pytest
from mcap.reader import make_reader

from paas import bus
from schemas import keys
from schemas.jsonschema_export import MESSAGES, render
from schemas.session import Tick
from services.recorder.core import (
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    UNKNOWN_SCHEMA,
    McapRecorder,
    message_type_of,
    publish_time_ns,
    read_messages,
)

SID = "u1"
T0 = 1_700_000_000_000_000_000


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _read(path: Path) -> list:
    with open(path, "rb") as f:
        return list(make_reader(f).iter_messages(log_time_order=False))


def test_key_table_maps_every_session_channel() -> None:
    assert message_type_of(keys.session_clock(SID)) == ("session_tick", Tick)
    expected = {
        keys.session_ground_truth(SID): "session_ground_truth",
        keys.session_route(SID): "session_route",
        keys.session_metrics(SID): "session_metrics",
        keys.session_agent_trajectory(SID): "session_agent_command",
        keys.session_planner_request(SID): "plan_request",
        keys.session_planner_reply(SID): "plan_reply",
    }
    for key, name in expected.items():
        assert message_type_of(key) == (name, MESSAGES[name])
    assert message_type_of(keys.session(SID, "other")) is None


def test_publish_time_from_stamp_else_log_time() -> None:
    assert publish_time_ns(msgpack.packb({"stamp": 1.25, "x": [1, 2]}), 7) == 1_250_000_000
    assert publish_time_ns(msgpack.packb({"tick": 3}), 7) == 7
    assert publish_time_ns(msgpack.packb({"stamp": "soon"}), 7) == 7
    assert publish_time_ns(msgpack.packb({"stamp": -1.0}), 7) == 7
    assert publish_time_ns(b"\xc1not msgpack", 7) == 7


def test_round_trip_channels_encodings_schemas(tmp_path: Path) -> None:
    path = tmp_path / "out.mcap"
    clock_key, gt_key, odd_key = keys.session_clock(SID), keys.session_ground_truth(SID), keys.session(SID, "odd")
    sent: dict[str, list[dict]] = {clock_key: [], gt_key: [], odd_key: []}
    with McapRecorder(path) as rec:
        for i in range(5):
            tick = Tick(session=SID, tick=i, stamp=i * 0.05)
            rec.write(clock_key, bus.encode(tick), T0 + i)
            sent[clock_key].append(msgpack.unpackb(bus.encode(tick)))
            gt = {"session": SID, "tick": i, "stamp": i * 0.05, "ego": {"x": 1.0, "y": 2.0, "yaw": 0.0, "v": 3.0}}
            rec.write(gt_key, msgpack.packb(gt), T0 + 100 + i)
            sent[gt_key].append(gt)
        rec.write(odd_key, msgpack.packb({"hello": "world"}), T0 + 999)
        sent[odd_key].append({"hello": "world"})
    assert rec.counts == {clock_key: 5, gt_key: 5, odd_key: 1}

    got: dict[str, list[dict]] = {k: [] for k in sent}
    for schema, channel, message in _read(path):
        assert channel.message_encoding == MESSAGE_ENCODING == "msgpack"
        assert schema is not None and schema.encoding == SCHEMA_ENCODING == "jsonschema"
        payload = msgpack.unpackb(message.data)
        got[channel.topic].append(payload)
        if channel.topic == odd_key:
            assert schema.data == UNKNOWN_SCHEMA and json.loads(schema.data) == {}
            assert message.publish_time == message.log_time == T0 + 999
        else:
            name = "session_tick" if channel.topic == clock_key else "session_ground_truth"
            assert schema.name == name
            assert schema.data.decode() == render(name, MESSAGES[name])
            assert message.publish_time == round(payload["stamp"] * 1e9)
    assert got == sent

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 11
    assert len(summary.chunk_indexes) >= 1
    assert sorted(c.topic for c in summary.channels.values()) == sorted(sent)


def test_periodic_flush_then_crash_keeps_complete_chunks(tmp_path: Path) -> None:
    path, crashed = tmp_path / "live.mcap", tmp_path / "crashed.mcap"
    clock = FakeClock()
    key = keys.session_clock(SID)
    rec = McapRecorder(path, flush_period=1.0, clock=clock)
    for i in range(20):
        rec.write(key, bus.encode(Tick(session=SID, tick=i, stamp=i * 0.05)), T0 + i)
    clock.now = 1.5
    rec.poll()  # the period passed: the open chunk goes to the file
    for i in range(20, 30):
        rec.write(key, bus.encode(Tick(session=SID, tick=i, stamp=i * 0.05)), T0 + i)  # not yet flushed
    shutil.copy(path, crashed)  # what a SIGKILL now would leave
    rec.close()

    ticks = [msgpack.unpackb(m.data)["tick"] for _, _, m in read_messages(crashed)]
    assert ticks == list(range(20))
    assert [msgpack.unpackb(m.data)["tick"] for _, _, m in read_messages(path)] == list(range(30))
    assert len(_read(path)) == 30


def test_flush_on_write_after_period_and_torn_tail(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    clock = FakeClock()
    key = keys.session_metrics(SID)
    rec = McapRecorder(path, flush_period=1.0, clock=clock)
    for i in range(10):
        clock.now = i * 0.3  # writes 4 (t=1.2) and 8 (t=2.4) land a period after the last flush
        rec.write(key, msgpack.packb({"stamp": float(i), "i": i}), T0 + i)
    data = path.read_bytes()
    rec.close()
    for cut in range(len(data), 8, -7):  # any torn tail still yields a prefix of the messages
        torn = tmp_path / "torn.mcap"
        torn.write_bytes(data[:cut])
        got = [msgpack.unpackb(m.data)["i"] for _, _, m in read_messages(torn)]
        assert got == list(range(len(got)))
    whole = tmp_path / "whole.mcap"
    whole.write_bytes(data)
    assert [msgpack.unpackb(m.data)["i"] for _, _, m in read_messages(whole)] == list(range(9))


def test_write_after_close_is_dropped(tmp_path: Path) -> None:
    rec = McapRecorder(tmp_path / "c.mcap")
    rec.close()
    assert rec.write(keys.session_clock(SID), b"\x80", T0) is False
    assert rec.dropped == 1
    rec.close()


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_compressions(tmp_path: Path, compression: str) -> None:
    path = tmp_path / f"{compression}.mcap"
    with McapRecorder(path, compression=compression, chunk_size=64) as rec:  # tiny chunks: several
        for i in range(50):
            rec.write(keys.session_route(SID), msgpack.packb({"i": i}), T0 + i)
    assert [msgpack.unpackb(m.data)["i"] for _, _, m in _read(path)] == list(range(50))


def test_cli_builds_config() -> None:
    from paas.cli import build_parser
    from paas.config import load_config
    from services.recorder.config import DEFAULT_KEYS, SERVICE, RecorderConfig

    args = build_parser("record").parse_args(["record", "o.mcap", "--connect", "tcp/127.0.0.1:7448"])
    assert args.command == "record" and args.output == "o.mcap"
    config = load_config(RecorderConfig, SERVICE, env={}, overrides={"output": args.output, "connect": args.connect})
    assert config.keys == DEFAULT_KEYS == f"{keys.ROOT}/**"
    assert config.connect == ["tcp/127.0.0.1:7448"] and config.flush_period_s == 1.0
