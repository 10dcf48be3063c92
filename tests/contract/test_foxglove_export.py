"""Foxglove export, bird's-eye render and the live Foxglove bridge, on a closed-loop scenario recorded by
`paas record` (real router, planner, simulator, pipeline and recorder processes)."""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import subprocess
import time
import uuid
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from paas.maps.towns import maps_dir
from schemas.planner import PlanReply, PlanRequest
from schemas.session import GroundTruth, PredictionSet
from services.recorder.core import message_type_of, messages_of_type, read_messages
from services.recorder.render import bgr
from services.recorder.scene import EGO_COLOR, RED
from tests.contract.test_replay import recorded_scenario
from tests.support.processes import REPO, Router, ServiceProcess, ServiceSet, free_port, paas_command
from tests.support.protobuf import fields as pb_fields

pytestmark = [
    pytest.mark.contract,
    pytest.mark.skipif(not maps_dir().is_dir(), reason=f"CARLA maps not found at {maps_dir()}"),
]


@pytest.fixture(scope="module")
def recording(router: Router, planner: ServiceProcess, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return recorded_scenario(router, tmp_path_factory.getbasetemp())


def _entity(scene_update: bytes) -> dict[int, list]:
    """The one SceneEntity (field 2 of SceneUpdate) of a layer's message."""
    (entity,) = pb_fields(scene_update)[2]
    return pb_fields(entity)


CUBES, LINES = 8, 11  # SceneEntity field numbers (foxglove.SceneEntity)


def requests_before_first_set(path: Path) -> int:
    """Plan requests recorded (file order) before the first PredictionSet: the export shows their hypotheses."""
    n = 0
    for _, channel, _ in read_messages(path):
        known = message_type_of(channel.topic)
        if known is not None and known[1] is PredictionSet:
            return n
        n += known is not None and known[1] is PlanRequest
    return n


@pytest.mark.timeout(180)
def test_export_writes_foxglove_schemas_with_one_message_per_source_frame(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "fox.mcap"
    done = subprocess.run(
        paas_command("export", "foxglove", str(recording), str(out)), capture_output=True, text=True, timeout=150
    )
    assert done.returncode == 0, done.stderr[-3000:]
    truths, requests = messages_of_type(recording, GroundTruth), messages_of_type(recording, PlanRequest)
    replies = messages_of_type(recording, PlanReply)
    # the pipeline publishes every request (while the planner works on it) and the reply as it came
    assert requests and [r.request_id for r in requests] == [r.request_id for r in replies]
    prediction_sets = messages_of_type(recording, PredictionSet)
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        channels = summary.channels
        schema_of = {c.topic: summary.schemas[c.schema_id].name for c in channels.values()}
        counts = {channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        assert all(c.message_encoding == "protobuf" for c in channels.values())
        actors = [m.data for _, _, m in reader.iter_messages(topics=["/actors"])]
        candidates = [m.data for _, _, m in reader.iter_messages(topics=["/planner/candidates"])]
    scene_topics = ["/map", "/route", "/actors", "/traffic_lights", "/predictions", "/reference_path"]
    scene_topics += ["/planner/candidates", "/planner/trajectory"]
    assert schema_of == {**dict.fromkeys(scene_topics, "foxglove.SceneUpdate"), "/tf": "foxglove.FrameTransforms"}
    assert counts == {
        "/map": 1,
        "/route": 1,
        "/actors": len(truths),
        "/traffic_lights": len(truths),
        "/tf": len(truths),
        "/reference_path": len(requests),
        # the prediction service's sets, and the requests' hypotheses until the first set arrived
        "/predictions": len(prediction_sets) + requests_before_first_set(recording),
        "/planner/candidates": len(replies),
        "/planner/trajectory": len(replies),
    }
    for i in (0, len(truths) // 2, len(truths) - 1):
        assert len(_entity(actors[i]).get(CUBES, [])) == 1 + len(truths[i].actors)  # ego + every actor
    assert sum(len(_entity(c).get(LINES, [])) for c in candidates) > len(candidates)  # recomputed candidates


@pytest.mark.timeout(120)
def test_render_png_and_mp4_of_the_recording(recording: Path, tmp_path: Path) -> None:
    png = tmp_path / "frame.png"
    done = subprocess.run(
        paas_command("render", str(recording), str(png), "--time", "8"), capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr[-3000:]
    img = cv2.imread(str(png))
    h, w = img.shape[:2]
    centre = img[h // 2 - 12 : h // 2 + 12, w // 2 - 24 : w // 2 + 24].reshape(-1, 3).astype(int)
    assert (np.abs(centre - bgr(EGO_COLOR)).sum(axis=1) < 10).sum() > 20, "the ego box at the image centre"
    reds = (np.abs(img.reshape(-1, 3).astype(int) - bgr(RED)).sum(axis=1) < 10).sum()
    assert reds > 100, "the chosen trajectory at cruising speed, red"
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50, "lanes, boxes, text: not a blank image"

    mp4 = tmp_path / "drive.mp4"
    done = subprocess.run(
        paas_command("render", str(recording), str(mp4), "--fps", "1", "--size", "320x240"),
        capture_output=True,
        text=True,
        timeout=100,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    sim_time = messages_of_type(recording, GroundTruth)[-1].stamp
    cap = cv2.VideoCapture(str(mp4))
    frames = cap.get(cv2.CAP_PROP_FRAME_COUNT)
    cap.release()
    assert abs(frames - (sim_time + 1)) <= 1, (frames, sim_time)


class WsClient:
    """A minimal WebSocket client (RFC 6455, stdlib only), enough of Foxglove's protocol for a test."""

    def __init__(self, port: int, timeout: float = 30.0) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
            ).encode()
        )
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            self.buf += self._chunk()
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        self.status = head.decode().splitlines()[0]

    def _chunk(self) -> bytes:
        chunk = self.sock.recv(65536)
        if not chunk:
            raise ConnectionError("server closed the connection")
        return chunk

    def _read(self, n: int) -> bytes:
        while len(self.buf) < n:
            self.buf += self._chunk()
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def recv(self) -> tuple[int, bytes]:
        """(opcode, payload) of the next frame (1 text, 2 binary)."""
        b0, b1 = self._read(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", self._read(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", self._read(8))[0]
        return b0 & 0x0F, self._read(n)

    def send_json(self, doc: dict) -> None:
        data, mask = json.dumps(doc).encode(), os.urandom(4)
        n = len(data)
        length = bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n)
        self.sock.sendall(bytes([0x81]) + length + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(data)))

    def close(self) -> None:
        mask = os.urandom(4)
        payload = struct.pack(">H", 1000)
        with_mask = bytes(c ^ mask[i % 4] for i, c in enumerate(payload))
        self.sock.sendall(bytes([0x88, 0x80 | len(payload)]) + mask + with_mask)
        self.sock.close()


@pytest.mark.timeout(240)
def test_live_bridge_advertises_the_scene_channels_and_streams_them(
    recording: Path, router: Router, services: ServiceSet
) -> None:
    port, sid = free_port(), f"live-{uuid.uuid4().hex[:6]}"
    services.start_service("foxglove", "fox-test", router.endpoint, "--port", str(port), "--session", sid)
    feeder = subprocess.Popen(
        paas_command("replay", str(recording), "--rate", "1", "--session", sid, "--connect", router.endpoint),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        cwd=REPO,
    )
    try:
        client = WsClient(port, timeout=90.0)  # a loaded machine starts the replay slowly
        assert client.status.startswith("HTTP/1.1 101"), client.status
        channels: dict[str, dict] = {}
        deadline = time.monotonic() + 40.0  # generous: a loaded 2-core machine starts processes slowly
        while time.monotonic() < deadline and not {"/actors", "/map", "/tf"} <= channels.keys():
            op, data = client.recv()
            if op == 1 and (doc := json.loads(data))["op"] == "advertise":
                channels.update({c["topic"]: c for c in doc["channels"]})
        assert channels["/actors"]["schemaName"] == "foxglove.SceneUpdate"
        assert channels["/map"]["schemaName"] == "foxglove.SceneUpdate"
        assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
        subs = {1: "/actors", 2: "/map"}
        client.send_json(
            {"op": "subscribe", "subscriptions": [{"id": i, "channelId": channels[t]["id"]} for i, t in subs.items()]}
        )
        got: Counter[str] = Counter()
        payloads: dict[str, bytes] = {}
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not (got["/actors"] >= 3 and got["/map"] >= 1):
            op, data = client.recv()
            if op == 2 and data[0] == 1:  # binary MessageData: op, subscription id, log time, payload
                topic = subs[int.from_bytes(data[1:5], "little")]
                got[topic] += 1
                payloads[topic] = data[13:]
        client.close()
    finally:
        feeder.kill()
        feeder.wait()
    assert got["/actors"] >= 3 and got["/map"] >= 1, got  # the map is sent again to a late subscriber
    assert len(_entity(payloads["/actors"]).get(CUBES, [])) >= 1
    assert len(_entity(payloads["/map"]).get(LINES, [])) == 2  # lane borders and centrelines
