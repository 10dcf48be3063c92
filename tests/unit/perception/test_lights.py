"""Traffic-light recognition: junction gating, ROI projection, the CNN and its pickle-free weights."""

from __future__ import annotations

import json
import math

import msgspec
import numpy as np
import pytest
import torch

from schemas.camera import LightObservations
from services.perception.lights.model import WEIGHTS, LightNet, LightNetConfig, WeightsError, load, save
from services.perception.lights.recognizer import LightRecognizer
from services.perception.lights.roi import JunctionGate, SignalModel, housing_roi
from services.simulator.sensors.camera import HOUSING, CameraConfig, camera_for


@pytest.fixture(scope="module")
def world():
    from services.simulator.world.scenario import SCENARIO_DIR, load_scenario
    from services.simulator.world.world import World

    return World(load_scenario(f"{SCENARIO_DIR}/red_light_queue.yaml"))


@pytest.fixture(scope="module")
def camera(world):
    return camera_for(world)


def _pose_before_stop(gate, entry, d):
    k = int(np.searchsorted(gate.s, entry.s - d))
    return float(gate.x[k]), float(gate.y[k]), float(gate.heading[k])


def test_signal_model_matches_the_rendered_housing():
    m = SignalModel()
    assert (m.centre_z, m.width, m.height) == (HOUSING.centre_z, HOUSING.width, HOUSING.height)


def test_gate_entries_are_the_worlds_governing_lights(world):
    route = world.route_message("t")
    gate = JunctionGate(world.roadmap, route.x, route.y, route.lanes)
    lc = world.lights
    truth = set()
    for i, el in enumerate(world.route_entry_lane):
        if el >= 0 and lc.light_of_lane[el] >= 0:
            truth.add((round(float(world.route_entry_s[i]), 3), lc.ids[lc.light_of_lane[el]]))
    mine = {(round(e.s, 3), gate.signals[k].id) for e in gate.entries for k in e.signals}
    assert mine == truth and len(mine) >= 1


def test_gating_reads_only_the_ego_lanes_light(world, camera):
    route = world.route_message("t")
    rec = LightRecognizer(world.roadmap, route)
    entry = rec.gate.entries[0]
    pose = _pose_before_stop(rec.gate, entry, 30.0)
    # Other traffic lights of the same junction project into the image too: gating is what keeps them out.
    others_in_view = 0
    for sig in rec.gate.signals:
        if sig.id in {rec.gate.signals[k].id for k in entry.signals}:
            continue
        if math.hypot(sig.x - pose[0], sig.y - pose[1]) > 80:
            continue
        roi, _ = housing_roi(sig.x, sig.y, pose, camera.K, camera.config.mount, 1280, 720, SignalModel())
        others_in_view += roi is not None
    assert others_in_view >= 1
    img = camera.render_world(world, pose)
    out = rec.observe(camera.image_message(img, session="t", tick=0, stamp=0.0), pose)
    assert [o.signal for o in out.observations] == [rec.gate.signals[k].id for k in entry.signals]
    ob = out.observations[0]
    # P_ego: the stop line straight ahead at about the route distance, in the body frame.
    assert ob.distance == pytest.approx(30.0, abs=1.0)
    assert ob.stop_x == pytest.approx(30.0, abs=1.5) and abs(ob.stop_y) < 2.0
    # Past the junction's stop line and beyond the route's signalised junctions: nothing governs.
    far = (float(rec.gate.x[-1]), float(rec.gate.y[-1]), float(rec.gate.heading[-1]))
    out2 = rec.observe_rgb(img, camera.K, camera.config.mount, far, session="t", tick=1, stamp=0.1)
    assert out2.state == "off" and out2.observations == [] and out2.junction == ""


def test_roi_of_a_known_signal_contains_its_projected_housing():
    cam_cfg = CameraConfig()
    from services.simulator.sensors.camera import Camera

    cam = Camera(cam_cfg)
    pose = (0.0, 0.0, 0.0)
    sx, sy = 40.0, -4.0
    roi, size = housing_roi(sx, sy, pose, cam.K, cam_cfg.mount, 1280, 720, SignalModel())
    assert roi is not None
    (u, v), _ = cam.project(np.array([[sx, sy, HOUSING.centre_z]]), pose)[0][0], None
    u0, v0, u1, v1 = roi
    assert u0 < u < u1 and v0 < v < v1
    depth = sx - cam_cfg.mount.x
    # The containing box's corners lie at depths depth +- h; its top edge images highest from the near
    # face, its bottom edge (above the camera) lowest from the far face: the pinhole gives the height exactly.
    h = SignalModel().width * math.sqrt(2.0) / 2
    zt = HOUSING.centre_z + 0.5 * HOUSING.height - cam_cfg.mount.z
    zb = HOUSING.centre_z - 0.5 * HOUSING.height - cam_cfg.mount.z
    assert size == pytest.approx(cam.K[1, 1] * (zt / (depth - h) - zb / (depth + h)))
    # Behind the camera: no ROI.
    assert housing_roi(-40.0, -4.0, pose, cam.K, cam_cfg.mount, 1280, 720, SignalModel())[0] is None


def test_cnn_forward_shapes():
    net = LightNet()
    out = net(torch.zeros(5, 3, 32, 16))
    assert out.shape == (5, 4)
    net2 = LightNet(LightNetConfig(input_h=64, input_w=32, channels=(4, 8)))
    assert net2(torch.zeros(2, 3, 64, 32)).shape == (2, 4)
    with pytest.raises(WeightsError):
        LightNet(LightNetConfig(input_h=30))


def test_npz_weights_round_trip_and_strict_loading(tmp_path):
    torch.manual_seed(0)
    net = LightNet()
    npz, js = save(net, tmp_path / "w")
    with np.load(npz, allow_pickle=False) as data:
        assert all(data[k].dtype == np.float32 for k in data.files)
    back = load(tmp_path / "w")
    x = torch.rand(3, 3, 32, 16)
    assert torch.equal(net.eval()(x), back(x))
    arrays = dict(np.load(npz, allow_pickle=False))
    # A missing tensor, a wrong shape, a wrong dtype, a pickled object array, a different architecture: refused.
    bad = dict(arrays)
    bad.pop("head.bias")
    np.savez(tmp_path / "missing.npz", **bad)
    bad = dict(arrays, **{"head.bias": np.zeros(5, np.float32)})
    np.savez(tmp_path / "shape.npz", **bad)
    bad = dict(arrays, **{"head.bias": arrays["head.bias"].astype(np.float64)})
    np.savez(tmp_path / "dtype.npz", **bad)
    bad = dict(arrays, **{"head.bias": np.array([object()], dtype=object)})
    np.savez(tmp_path / "pickle.npz", **bad)
    for stem in ("missing", "shape", "dtype", "pickle"):
        (tmp_path / f"{stem}.json").write_text(js.read_text())
        with pytest.raises(WeightsError):
            load(tmp_path / stem)
    cfg = json.loads(js.read_text())
    cfg["channels"] = [4, 8, 16]
    (tmp_path / "arch.json").write_text(json.dumps(cfg))
    np.savez(tmp_path / "arch.npz", **arrays)
    with pytest.raises(WeightsError):
        load(tmp_path / "arch")
    with pytest.raises(WeightsError, match="missing"):
        load(tmp_path / "nothing")


def test_shipped_weights_are_small_and_load():
    assert WEIGHTS.with_suffix(".npz").stat().st_size < 200_000
    net = load()
    assert net.config.train.get("held_out_accuracy", 0) > 0.95


@pytest.mark.parametrize("state", ["red", "green", "yellow", "off"])
@pytest.mark.parametrize("distance", [15.0, 30.0, 60.0])
def test_shipped_weights_classify_rendered_lights(world, camera, state, distance):
    route = world.route_message("t")
    rec = LightRecognizer(world.roadmap, route)
    entry = rec.gate.entries[0]
    pose = _pose_before_stop(rec.gate, entry, distance)
    lc = world.lights
    code = {"green": 0, "yellow": 1, "red": 2, "off": 3}[state]
    saved = lc.state.copy()
    try:
        lc.state = np.full(len(lc.ids), code, dtype=np.int8)
        img = camera.render(pose, lights=camera.lights_of(world))  # buildings, no NPC in front of the light
    finally:
        lc.state = saved
    out = rec.observe(camera.image_message(img, session="t", tick=0, stamp=0.0), pose)
    assert out.status == "ok"
    assert out.state == state, (out.state, out.observations)
    assert out.confidence > 0.8


def test_bad_image_is_rejected_and_counted(world, camera):
    rec = LightRecognizer(world.roadmap, world.route_message("t"))
    msg = camera.image_message(np.zeros((720, 1280, 3), np.uint8), session="t", tick=0, stamp=0.0)
    out = rec.observe(msgspec.structs.replace(msg, data=b"\xff\xd8garbage"), (0.0, 0.0, 0.0))
    assert out.status == "error" and out.error is not None and out.error.code == "invalid_value"
    assert rec.errors == 1
    wire = msgspec.msgpack.decode(msgspec.msgpack.encode(out), type=LightObservations)
    assert wire.status == "error"


def test_far_side_head_is_in_view_at_the_stop_line(world, camera):
    from services.simulator.sensors.camera import signal_heads

    route = world.route_message("t")
    gate = JunctionGate(world.roadmap, route.x, route.y, route.lanes)
    entry = gate.entries[0]
    sig = gate.signals[entry.signals[0]]
    heads = signal_heads(world.roadmap, sig)
    assert len(heads) == 2 and heads[0][:2] == (sig.x, sig.y)
    (nx, ny, h), (fx, fy, h2) = heads
    assert h == h2
    # The far head is across the junction, along the approach.
    assert (fx - nx) * math.cos(h) + (fy - ny) * math.sin(h) >= 6.0
    # Waiting with the front bumper at the stop line: the near head is out of the image, the far one in it.
    pose = (entry.stop_x - math.cos(h) * 2.4, entry.stop_y - math.sin(h) * 2.4, h)
    m = camera.config.mount
    near_roi, _ = housing_roi(nx, ny, pose, camera.K, m, 1280, 720, SignalModel())
    far_roi, _ = housing_roi(fx, fy, pose, camera.K, m, 1280, 720, SignalModel())
    assert near_roi is None and far_roi is not None


def test_refine_roi_recentres_on_the_dark_housing():
    from services.perception.lights.recognizer import refine_roi

    img = np.full((200, 300, 3), 180, np.uint8)
    img[80:120, 150:165] = 35  # the housing: 15 x 40 px, near-black
    img[85:95, 153:162] = (255, 35, 25)  # a lit lamp inside it
    projected = (120, 70, 150, 110)  # the projection, shifted 22 px left by a pose error
    roi = refine_roi(img, projected, 40.0, 30.0, SignalModel())
    u0, v0, u1, v1 = roi
    assert u0 < 150 and u1 > 165 and v0 < 80 and v1 > 120
    assert abs(0.5 * (u0 + u1) - 157.5) <= 1.0 and abs(0.5 * (v0 + v1) - 100) <= 1.0
    # No blob of the expected size (here: expecting 100 px tall): the projected ROI stays.
    assert refine_roi(img, projected, 100.0, 30.0, SignalModel()) == projected
