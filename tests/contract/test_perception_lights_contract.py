"""The perception service's camera half over real Zenoh: simulator images in, traffic-light states out.

A real router, `paas simulator --camera --lidar` on red_light_queue (the ego's light is red for the
first 13 s), the baseline pipeline as the lockstep agent, `paas localization`, and `paas perception`
(LiDAR and camera, `pose_source` auto: ground truth until the localization estimates arrive, then those). The light states must match the
simulator's ground truth of the same tick for most frames and never say green when it is red; bad
images injected on the camera key are answered with counted `invalid_value` errors while the service
keeps answering the simulator's frames. Also: the start-up helpers `bus.fetch_map_text` /
`bus.fetch_route` against a real queryable, and a missing weights file failing at start.
"""

from __future__ import annotations

import contextlib
import queue
import re
import subprocess
import time

import msgpack
import msgspec
import numpy as np
import pytest

from paas import bus
from paas.launcher import ServiceProcess, child_env, paas_command, running_services
from schemas import keys
from schemas.camera import CameraImage, LightObservations
from schemas.perception import TrackedObjects
from schemas.session import GroundTruth, MapReply, Route
from tests.support.json_schema import validate_wire

BAD_TICK = 10**6


@pytest.mark.contract
@pytest.mark.timeout(150)
def test_simulator_camera_gives_light_states_matching_the_ground_truth_and_bad_images_errors():
    sid = "lights-sim"
    with running_services(planners=0) as stack:
        sess = stack.session
        obs: queue.Queue = queue.Queue()
        truth: dict[int, dict[str, str]] = {}
        last_image: list[bytes] = []
        track_latency: list[float] = []

        def on_gt(smp) -> None:
            gt = bus.decode(smp.payload.to_bytes(), GroundTruth)
            truth[gt.tick] = {tl.id: tl.state for tl in gt.traffic_lights}

        def on_image(smp) -> None:
            last_image[:] = [smp.payload.to_bytes()]

        def on_tracks(smp) -> None:
            t = bus.decode(smp.payload.to_bytes(), TrackedObjects)
            if t.status == "ok":
                track_latency.append(t.latency)

        subs = [
            sess.declare_subscriber(keys.session_light_observations(sid), lambda s: obs.put(s.payload.to_bytes())),
            sess.declare_subscriber(keys.session_ground_truth(sid), on_gt),
            sess.declare_subscriber(keys.session_camera(sid), on_image),
            sess.declare_subscriber(keys.session_tracks(sid), on_tracks),
        ]
        ep = stack.endpoint
        perception = ServiceProcess(
            "perception-lights", paas_command("perception", "--session", sid, "--connect", ep, "--instance", "perc-l")
        )
        simulator = ServiceProcess(
            "simulator-camera",
            paas_command(
                "simulator",
                *("--scenario", "scenarios/red_light_queue.yaml", "--session", sid, "--connect", ep),
                *("--camera", "--lidar"),
            ),
        )
        procs = [perception, simulator]
        good: list[tuple[bytes, LightObservations]] = []
        errors: list[tuple[bytes, LightObservations]] = []
        after_error: list[LightObservations] = []
        try:
            # The simulator serves map and route at once but steps only when its lockstep agent is alive:
            # the agent starts once perception is ready, so perception sees the run from its first frames.
            stack.watch.wait_for(keys.alive("perception", "perc-l"), timeout=60.0, proc=perception)
            agent = ("--session", sid, "--connect", ep, "--agent", "baseline", "--ego-source", "ground_truth")
            procs.append(ServiceProcess("pipeline-lights", paas_command("pipeline", *agent)))
            # Localization starts with the run: `pose_source` auto moves to its estimate once estimates arrive.
            loc = ("--session", sid, "--connect", ep, "--instance", "loc-l")
            procs.append(ServiceProcess("localization-lights", paas_command("localization", *loc)))

            def drain(timeout: float) -> None:
                raw = obs.get(timeout=timeout)
                msg = bus.decode(raw, LightObservations)  # the msgspec type validates it
                if msg.tick >= BAD_TICK:
                    errors.append((raw, msg))
                elif msg.status == "ok":
                    good.append((raw, msg))
                    if errors:
                        after_error.append(msg)

            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and sum(m.state != "off" for _, m in good) < 25:
                drain(timeout=30.0)
            # Two bad images (a corrupt JPEG, a wrong size): the newest frame wins, so one may be overtaken
            # by the simulator's next frame and dropped; publish again until its answer comes.
            image = bus.decode(last_image[0], CameraImage)
            bad = [
                msgspec.structs.replace(image, tick=BAD_TICK, data=b"not a jpeg" + image.data[64:]),
                msgspec.structs.replace(image, tick=BAD_TICK + 1, width=image.width // 2),
            ]
            for b in bad:
                for _ in range(10):
                    bus.publish(sess, keys.session_camera(sid), b, block=True)
                    t_end = time.monotonic() + 2.0
                    while time.monotonic() < t_end and not any(m.tick == b.tick for _, m in errors):
                        with contextlib.suppress(queue.Empty):
                            drain(timeout=0.2)
                    if any(m.tick == b.tick for _, m in errors):
                        break
            t_end = time.monotonic() + 20.0
            while time.monotonic() < t_end and not after_error:
                drain(timeout=20.0)
        finally:
            for p in procs:  # perception first: its closing report lands in its log
                p.stop(timeout=10.0)
            log_text = perception.log_path.read_text(errors="replace")
            for p in procs:
                p.cleanup()
            for sub in subs:
                sub.undeclare()

    # Schema-valid on the wire: plain msgpack against the generated JSON Schema (the msgspec type decoded above).
    validate_wire("session_light_observations", msgpack.unpackb(good[-1][0], raw=False))
    validate_wire("session_light_observations", msgpack.unpackb(errors[0][0], raw=False))
    msgs = [m for _, m in good]
    sources = [m.pose_source for m in msgs]
    assert sources[-1] == "localization" and set(sources) <= {"ground_truth", "localization"}
    assert "ground_truth" not in sources[sources.index("localization") :], "auto switches once, for good"
    governed = [m for m in msgs if m.observations]
    assert len(governed) >= 25, f"{len(governed)} frames with a governing light"
    # The ego's light (the one the recogniser names) per the simulator's ground truth of the same tick.
    pairs = [(m.state, truth[m.tick][m.observations[0].signal]) for m in governed if m.tick in truth]
    assert len(pairs) >= 20
    agree = sum(s == t for s, t in pairs) / len(pairs)
    assert agree >= 0.8, pairs
    assert not any(s == "green" and t == "red" for s, t in pairs), "never green when the light is red"
    assert "red" in {t for _, t in pairs}, "the scenario's light is red for its first 13 s"
    # Bad images: structured errors, counted, and the service answers the simulator's next frame.
    got = {m.tick: m for _, m in errors}
    assert set(got) == {BAD_TICK, BAD_TICK + 1}
    assert all(m.status == "error" and m.error.code == "invalid_value" for m in got.values())
    assert "JPEG" in got[BAD_TICK].error.message and "x720" in got[BAD_TICK + 1].error.message
    assert after_error and after_error[-1].status == "ok"
    counts = [int(n) for n in re.findall(r"'bad_images': (\d+)", log_text)]
    assert counts and counts[-1] == 2, log_text[-2000:]
    lat = np.array([m.latency for m in msgs]) * 1e3
    print(
        f"\ncamera -> light state in the service: median {np.median(lat):.1f} ms, p95 {np.percentile(lat, 95):.1f} ms"
        f" ({len(lat)} frames); LiDAR -> tracks: median {np.median(track_latency) * 1e3:.1f} ms"
    )
    assert np.median(lat) < 1000.0 and track_latency


@pytest.mark.contract
@pytest.mark.timeout(60)
def test_start_up_fetch_helpers_retry_until_served_and_time_out_naming_the_key():
    sid = "fetch-help"
    with running_services(planners=0) as stack, bus.ServiceRuntime("fetchtest", "f1", session=stack.session) as rt:
        with pytest.raises(TimeoutError, match=f"no route for session {sid}"):
            bus.fetch_route(rt, sid, timeout=0.3, deadline=time.monotonic() + 0.5)
        replies = iter([MapReply(status="error"), MapReply(xodr="")])  # not there yet, twice

        def on_map(_payload: bytes) -> bytes:
            return bus.encode(next(replies, MapReply(town="T", xodr="<OpenDRIVE/>")))

        route = Route(session=sid, town="T", x=[0.0, 1.0], y=[0.0, 0.0], lanes=["1:0:-1", "1:0:-1"])
        with bus.ServiceRuntime("fetchsrv", "s1", session=stack.session) as srv:
            srv.serve(keys.session_map(sid), on_map, lambda e: bus.encode(MapReply(status="error")))
            srv.serve(keys.session_route(sid), lambda _p: bus.encode(route), lambda e: b"")
            deadline = time.monotonic() + 20.0
            assert bus.fetch_map_text(rt, sid, timeout=2.0, deadline=deadline) == "<OpenDRIVE/>"
            assert bus.fetch_route(rt, sid, timeout=2.0, deadline=deadline) == route
            rt.request_stop()
            assert bus.fetch_route(rt, "nobody", timeout=0.3, deadline=deadline) is None  # stopping: no wait


@pytest.mark.contract
@pytest.mark.timeout(60)
def test_missing_light_weights_fail_at_start_with_the_path(tmp_path):
    missing = tmp_path / "lightnet"
    cmd = paas_command("perception", "--session", "s1", "--connect", "tcp/127.0.0.1:9")
    done = subprocess.run(
        cmd, env=child_env({"PAAS_PERCEPTION_LIGHTS_WEIGHTS": str(missing)}), capture_output=True, text=True, timeout=50
    )
    assert done.returncode == 1
    assert f"{missing}.npz" in done.stdout + done.stderr and "missing" in done.stdout + done.stderr


@pytest.mark.contract
@pytest.mark.timeout(60)
def test_missing_refiner_weights_fail_at_start_with_the_path(tmp_path):
    missing = tmp_path / "refiner.npz"
    cmd = paas_command("perception", "--session", "s1", "--connect", "tcp/127.0.0.1:9", "--no-camera")
    done = subprocess.run(
        cmd,
        env=child_env({"PAAS_PERCEPTION_DETECTOR": "refined", "PAAS_PERCEPTION_WEIGHTS": str(missing)}),
        capture_output=True,
        text=True,
        timeout=50,
    )
    assert done.returncode == 1
    out = done.stdout + done.stderr
    assert str(missing) in out and "not found" in out and "refine.train" in out
