"""The learned LiDAR detector: voxelisation, shapes, decoding/NMS, weights (npz, strict), shipped weights, training."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from services.perception.learned import weights
from services.perception.learned.decode import boxes_at, circle_nms, decode
from services.perception.learned.model import CLASSES, REG, ModelConfig, PillarNet, collate
from services.perception.learned.pillars import FEATURES, Grid, voxelise
from services.perception.learned.targets import encode
from services.perception.learned.train import Frame, step

torch.set_num_threads(1)  # the machine's cores are shared; more threads only spin

TINY = ModelConfig(grid=Grid(extent=12.8, pillar=0.4), pfn_channels=8, channels=(8, 16, 16), head_channels=8)


def _cloud(rng, n=3000, extent=14.0):
    p = np.empty((n, 4), dtype=np.float32)
    p[:, :2] = rng.uniform(-extent, extent, (n, 2))
    p[:, 2] = rng.uniform(-0.8, 3.8, n)
    p[:, 3] = rng.uniform(0, 1, n)
    return p


def test_voxelise_matches_a_brute_force_reference():
    rng = np.random.default_rng(3)
    g = TINY.grid
    pts = _cloud(rng)
    pil = voxelise(pts, g)
    groups: dict[int, list[np.ndarray]] = {}
    for q in pts.astype(np.float64):
        ix, iy = math.floor((q[0] + g.extent) / g.pillar), math.floor((q[1] + g.extent) / g.pillar)
        if 0 <= ix < g.n and 0 <= iy < g.n and g.z_min <= q[2] < g.z_max:
            groups.setdefault(iy * g.n + ix, []).append(q)
    assert sorted(groups) == pil.cells.tolist()
    assert len(pil.features) == sum(len(v) for v in groups.values()) and pil.features.shape[1] == FEATURES
    for f, pi in zip(pil.features, pil.point_pillar, strict=True):
        cell = int(pil.cells[pi])
        members = np.array(groups[cell])
        mean = members[:, :3].mean(axis=0)
        cx = (cell % g.n + 0.5) * g.pillar - g.extent
        cy = (cell // g.n + 0.5) * g.pillar - g.extent
        want = np.concatenate((f[:4], f[:3] - mean, [f[0] - cx, f[1] - cy]))
        assert np.allclose(f, want, atol=1e-4)
        assert any(np.allclose(f[:4], m, atol=1e-6) for m in members)  # the point is one of its pillar's


def test_forward_shapes_for_a_batch():
    net = PillarNet(TINY).eval()
    rng = np.random.default_rng(0)
    pil = [voxelise(_cloud(rng), TINY.grid), voxelise(_cloud(rng, 500), TINY.grid)]
    with torch.no_grad():
        heat, reg = net(*collate(pil, TINY.grid), batch=2)
    m = TINY.grid.n // 2
    assert heat.shape == (2, len(CLASSES), m, m) and reg.shape == (2, REG, m, m)
    # The two sweeps do not leak into each other: sweep 1 alone gives the same output.
    with torch.no_grad():
        h1, r1 = net(*collate(pil[1:], TINY.grid), batch=1)
    assert torch.allclose(h1[0], heat[1], atol=1e-5) and torch.allclose(r1[0], reg[1], atol=1e-5)


def test_decoding_of_hand_made_head_outputs_and_nms():
    m, cell, ext = TINY.out_n, TINY.cell, TINY.grid.extent
    heat = torch.full((3, m, m), -10.0)
    reg = torch.zeros((REG, m, m))
    # A vehicle at cell (jx=20, jy=10) with offset (0.25, 0.75), z 0.75, size 4.5 x 1.8 x 1.5, yaw 0.3.
    yaw = 0.3
    heat[0, 10, 20] = 3.0
    reg[:, 10, 20] = torch.tensor([0.25, 0.75, 0.75, math.log(4.5), math.log(1.8), math.log(1.5),
                                   math.sin(2 * yaw), math.cos(2 * yaw)])  # fmt: skip
    heat[0, 10, 21] = 2.0  # its neighbour: not a 3x3 peak
    heat[1, 5, 5] = 0.0  # a pedestrian at score 0.5
    boxes, cls, score = decode(heat, reg, TINY, threshold=0.3)
    assert cls.tolist() == [0, 1] and score[0] == pytest.approx(1 / (1 + math.exp(-3.0)), abs=1e-6)
    assert boxes[0, 0] == pytest.approx((20.25) * cell - ext, abs=1e-5)
    assert boxes[0, 1] == pytest.approx((10.75) * cell - ext, abs=1e-5)
    assert np.allclose(boxes[0, 2:], [0.75, 4.5, 1.8, 1.5, yaw], atol=1e-5)
    assert boxes[1, 0] == pytest.approx(5 * cell - ext) and boxes[1, 1] == pytest.approx(5 * cell - ext)
    # Regression decoding at given cells equals the above.
    assert np.allclose(boxes_at(reg, np.array([10 * m + 20]), TINY)[0], boxes[0])
    # Circle NMS: of three centres, the weaker one within the radius of a better one is dropped.
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 3.0]])
    assert circle_nms(xy, np.array([0.5, 0.9, 0.7]), 1.5).tolist() == [1, 2]
    assert circle_nms(xy, np.array([0.5, 0.9, 0.7]), 0.5).tolist() == [1, 2, 0]


def test_weights_round_trip_is_exact_and_strict(tmp_path):
    torch.manual_seed(0)
    net = PillarNet(TINY).eval()
    path = tmp_path / "w.npz"
    weights.save(net, path, {"note": "test"})
    loaded, meta = weights.load(path)
    assert meta == {"note": "test"} and loaded.config == TINY
    pil = voxelise(_cloud(np.random.default_rng(1)), TINY.grid)
    with torch.no_grad():
        a, b = net(*collate([pil], TINY.grid)), loaded(*collate([pil], TINY.grid))
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    with np.load(path, allow_pickle=False) as z:  # loads without pickle
        arrays = {k: z[k] for k in z.files}
    assert all(v.dtype == np.float32 for v in arrays.values())
    bad = dict(arrays)
    bad.pop("pfn.weight")
    np.savez(tmp_path / "w.npz", allow_pickle=False, **bad)
    with pytest.raises(weights.WeightsError, match="missing keys"):
        weights.load(path)
    bad = dict(arrays, **{"pfn.weight": np.zeros((3, 3), np.float32)})
    np.savez(tmp_path / "w.npz", allow_pickle=False, **bad)
    with pytest.raises(weights.WeightsError, match="shape"):
        weights.load(path)
    path.write_bytes(b"not a zip file at all")
    with pytest.raises(weights.WeightsError, match="readable"):
        weights.load(path)
    with pytest.raises(weights.WeightsError, match="not found"):
        weights.load(tmp_path / "missing.npz")


def test_shipped_weights_find_a_car_15_m_ahead_in_a_simulated_sweep():
    from schemas.perception import Extrinsics
    from services.perception.learned.detector import LearnedDetector
    from services.simulator.sensors.lidar import Boxes, Lidar, LidarConfig

    det = LearnedDetector()
    lidar = Lidar(LidarConfig(), None, seed=4)
    car = Boxes(*(np.array([v]) for v in (15.0, 0.0, 0.0, 4.5, 1.8, 1.5)), np.array([0]), np.array([0.7]))
    scan = lidar.scan((0.0, 0.0, 0.0), car, ["car"], ["vehicle"])
    found = [d for d in det.detect(scan.points, Extrinsics(z=1.9)) if d.kind == "vehicle"]
    assert found, "no vehicle detected"
    best = min(found, key=lambda d: math.hypot(d.x - 15.0, d.y))
    assert math.hypot(best.x - 15.0, best.y) < 0.5
    assert abs((best.yaw + 0.5 * math.pi) % math.pi - 0.5 * math.pi) < 0.2
    assert best.confidence > 0.3 and best.points > 20


def test_two_training_steps_reduce_the_loss():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = PillarNet(TINY)
    frames = []
    for k in range(2):
        # A car-shaped cluster of points and the ground, with its box.
        x0, y0 = 4.0 * k - 2.0, 3.0
        car = np.column_stack((rng.uniform(x0 - 2.25, x0 + 2.25, 400), rng.uniform(y0 - 0.9, y0 + 0.9, 400),
                               rng.uniform(0.2, 1.5, 400), np.full(400, 0.6)))  # fmt: skip
        ground = np.column_stack((rng.uniform(-12, 12, (2000, 2)), np.zeros(2000), np.full(2000, 0.2)))
        pts = np.concatenate((car, ground)).astype(np.float32)
        box = np.array([[x0, y0, 0.75, 4.5, 1.8, 1.5, 0.0]], dtype=np.float32)
        frames.append(Frame(pts, box, np.array([0]), np.array([400])))
    assert len(encode(frames[0].boxes, frames[0].classes, frames[0].returns, TINY).index) == 1
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    first, _ = step(net, opt, frames)
    step(net, opt, frames)
    third, _ = step(net, opt, frames)  # the loss after two steps
    assert third < first


def test_missing_weights_fail_at_start_with_a_clear_message(tmp_path):
    from services.perception.detector import DetectorConfig
    from services.perception.pipeline import Perception

    with pytest.raises(weights.WeightsError, match=r"not found: .*none\.npz"):
        Perception(DetectorConfig(kind="learned", weights=str(tmp_path / "none.npz")))
    with pytest.raises(ValueError, match="kind"):
        Perception(DetectorConfig(kind="magic"))
