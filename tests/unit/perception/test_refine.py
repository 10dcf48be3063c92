"""The two-stage detector (services.perception.refine): crops, box deltas, matching, the network, weights,
and the shipped refiner on simulated sweeps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from schemas.perception import DetectedObject, Extrinsics
from services.perception.boxes import bev_iou
from services.perception.detector import DetectorConfig, classical, detect
from services.perception.refine import weights
from services.perception.refine.crops import (
    GLOBAL_FEATURES,
    MARGIN,
    POINTS,
    PRIOR,
    apply_delta,
    box_frame_delta,
    crops,
    mirror,
    proposal_array,
)
from services.perception.refine.model import Refiner, RefinerConfig
from services.perception.refine.targets import match
from services.perception.refine.train import fit_iou, loss
from services.simulator.sensors.lidar import Boxes, Lidar, LidarConfig

TINY = RefinerConfig(point_channels=(8, 16), head_channels=(16,))
MOUNT = Extrinsics(z=1.9)


def det(kind="vehicle", x=10.0, y=2.0, yaw=0.3, length=4.5, width=1.8, height=1.5, conf=0.8, points=50):
    return DetectedObject(kind=kind, confidence=conf, x=x, y=y, z=0.5 * height, yaw=yaw, length=length, width=width,
                          height=height, points=points)  # fmt: skip


def test_crop_holds_the_points_around_the_box_in_its_own_frame():
    props = proposal_array([det()])
    c, s = math.cos(0.3), math.sin(0.3)
    local = np.array(
        [[1.0, 0.5, 0.7], [-2.0, -0.8, 1.2], [2.25 + MARGIN - 0.01, 0.0, 0.3], [2.25 + MARGIN + 0.1, 0.0, 0.3]]
    )
    world = np.column_stack(
        (10.0 + c * local[:, 0] - s * local[:, 1], 2.0 + s * local[:, 0] + c * local[:, 1], local[:, 2])
    )
    pts, mask, glob = crops(world, props)
    assert pts.shape == (1, POINTS, 4) and glob.shape == (1, GLOBAL_FEATURES)
    assert mask.sum() == 3  # the last point is beyond the margin
    np.testing.assert_allclose(pts[0, :3, :3], local[:3], atol=1e-5)
    # Depth along the sensor ray behind the box centre.
    np.testing.assert_allclose(pts[0, :3, 3], np.hypot(world[:3, 0], world[:3, 1]) - math.hypot(10.0, 2.0), atol=1e-5)
    assert glob[0, 0] == pytest.approx(math.hypot(10.0, 2.0) / 70.0)
    assert glob[0, 7] == 1.0 and glob[0, 8] == glob[0, 9] == 0.0  # one-hot vehicle
    assert glob[0, 1] == pytest.approx(math.cos(math.atan2(2.0, 10.0) - 0.3), abs=1e-6)


def test_crowded_crop_keeps_its_points_spread_evenly_and_deterministically():
    rng = np.random.default_rng(0)
    many = np.column_stack((rng.uniform(8, 12, 1000), rng.uniform(1.5, 2.5, 1000), rng.uniform(0, 1.5, 1000)))
    props = proposal_array([det(yaw=0.0)])
    a, ma, _ = crops(many, props)
    b, _, _ = crops(many, props)
    assert ma.all() and (a == b).all()
    # Evenly over the scan order: the chosen indices span the whole array.
    chosen = [
        int(np.flatnonzero((np.abs(many[:, 0] - 10 - p[0]) < 1e-5) & (np.abs(many[:, 1] - 2 - p[1]) < 1e-5))[0])
        for p in a[0]
    ]
    assert chosen == sorted(chosen) and chosen[0] == 0 and chosen[-1] >= 1000 - 1000 // POINTS - 1
    assert len(set(chosen)) == POINTS


def test_box_deltas_round_trip_modulo_pi():
    rng = np.random.default_rng(1)
    props = proposal_array([det(x=float(x), y=float(y), yaw=float(t)) for x, y, t in rng.uniform(-3, 3, (20, 3))])
    cls = rng.integers(0, 3, 20)
    size = PRIOR[cls] * np.exp(rng.uniform(-1.5, 1.5, (20, 2)))  # within the clip of +-2 in log size
    boxes = np.column_stack((props[:, 0] + rng.normal(0, 1, 20), props[:, 1] + rng.normal(0, 1, 20),
                             rng.uniform(-3, 3, 20), size))  # fmt: skip
    delta, heading_bin = box_frame_delta(props, boxes, cls)
    assert (np.abs(delta[:, 4]) <= 0.25 * math.pi + 1e-12).all() and set(heading_bin.tolist()) <= {0, 1}
    back = apply_delta(props, delta, heading_bin, cls)
    np.testing.assert_allclose(back[:, [0, 1, 3, 4]], boxes[:, [0, 1, 3, 4]], atol=1e-9)
    dyaw = (back[:, 2] - boxes[:, 2] + 0.5 * math.pi) % math.pi - 0.5 * math.pi
    np.testing.assert_allclose(dyaw, 0.0, atol=1e-9)
    for b, t in zip(back, boxes, strict=True):
        assert bev_iou(tuple(b), tuple(t)) == pytest.approx(1.0, abs=1e-9)
    # A box turned by 90 degrees from its proposal is heading bin 1, residual 0; sizes from the class's anchor.
    turned = np.column_stack(
        (props[:, 0], props[:, 1], props[:, 2] + 0.5 * math.pi, np.full(20, 4.5), np.full(20, 1.8))
    )
    d, b = box_frame_delta(props, turned, np.zeros(20, np.int64))
    assert (b == 1).all()
    np.testing.assert_allclose(d, 0.0, atol=1e-9)


def test_mirror_flips_the_lateral_coordinates_and_the_bearing():
    pts, _, glob = crops(np.array([[10.0, 2.5, 0.5]]), proposal_array([det(yaw=0.0)]))
    p, g = mirror(pts, glob)
    assert p[0, 0, 1] == pytest.approx(-pts[0, 0, 1]) and p[0, 0, 0] == pts[0, 0, 0]
    assert g[0, 2] == pytest.approx(-glob[0, 2]) and g[0, 1] == glob[0, 1]


def test_matching_labels_proposals_by_the_box_they_stand_for():
    truth = np.array([[10.3, 2.0, 0.75, 4.5, 1.8, 1.5, 0.25], [30.0, -5.0, 0.9, 0.5, 0.5, 1.8, 0.0],
                      [50.0, 0.0, 0.75, 4.5, 1.8, 1.5, 0.0]], dtype=np.float32)  # fmt: skip
    classes, returns = np.array([0, 1, 0]), np.array([200, 12, 2])
    props = proposal_array(
        [det(), det("vehicle", 30.1, -5.0, 0.0, 0.6, 0.5), det(x=-20.0), det(x=50.5, y=0.3, yaw=0.0)]
    )
    labels, weight, deltas, heading_bin, target = match(props, truth, classes, returns)
    assert labels.tolist() == [1, 2, 0, 1]  # car, pedestrian (whatever the classical class), background, car
    assert weight.tolist() == [1.0, 1.0, 1.0, 0.0]  # the last car has 2 returns: don't care
    d = deltas[:2].astype(np.float64)
    fitted = apply_delta(props[:2], d, heading_bin[:2], labels[:2] - 1)
    assert bev_iou(tuple(fitted[0]), (10.3, 2.0, 0.25, 4.5, 1.8)) == pytest.approx(1.0, abs=1e-5)
    assert bev_iou(tuple(fitted[1]), (30.0, -5.0, 0.0, 0.5, 0.5)) == pytest.approx(1.0, abs=1e-5)
    iou = fit_iou(props[:2], d, heading_bin[:2], target[:2], labels[:2])
    np.testing.assert_allclose(iou, 1.0, atol=1e-5)


def test_padding_never_changes_the_output():
    torch.manual_seed(0)
    net = Refiner(TINY).eval()
    pts = torch.randn(3, POINTS, 4)
    mask = torch.zeros(3, POINTS, dtype=torch.bool)
    mask[:, :10] = True
    glob = torch.randn(3, GLOBAL_FEATURES)
    a = net(pts, mask, glob)
    pts2 = pts.clone()
    pts2[:, 10:] = 100.0 * torch.randn(3, POINTS - 10, 4)
    b = net(pts2, mask, glob)
    for x, y in zip(a, b, strict=True):
        torch.testing.assert_close(x, y)
    assert a[0].shape == (3, 4) and a[1].shape == (3, 3, 5) and a[2].shape == (3, 3, 2) and a[3].shape == (3,)
    # An untrained net starts at the proposal with the class's anchor size: all deltas zero.
    np.testing.assert_allclose(a[1].detach().numpy(), 0.0, atol=1e-6)


def test_training_steps_reduce_the_loss():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = Refiner(TINY)
    n = 64
    props = proposal_array([det(x=float(x), y=float(y)) for x, y in rng.uniform(5, 40, (n, 2))])
    truth = props[:, :5].copy()
    truth[:, 0] += 0.5
    obstacles = np.concatenate([np.column_stack((rng.normal(p[0], 1.0, 40), rng.normal(p[1], 0.5, 40), rng.uniform(0, 1.5, 40)))
                                for p in props])  # fmt: skip
    pts, mask, glob = crops(obstacles, props)
    label = np.where(np.arange(n) % 2 == 0, 1, 0)
    delta, heading_bin = box_frame_delta(props, truth, np.zeros(n, np.int64))
    batch = {
        "points": torch.from_numpy(pts), "mask": torch.from_numpy(mask), "global": torch.from_numpy(glob),
        "label": torch.from_numpy(label), "weight": torch.ones(n), "delta": torch.from_numpy(delta.astype(np.float32)),
        "heading_bin": torch.from_numpy(heading_bin), "proposal": torch.from_numpy(props), "target": torch.from_numpy(truth),
    }  # fmt: skip
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    first, _ = loss(net, batch, 1.0)
    for _ in range(20):
        total, _ = loss(net, batch, 1.0)
        opt.zero_grad()
        total.backward()
        opt.step()
    assert total.item() < 0.7 * first.item()


def test_weights_round_trip_and_clear_errors(tmp_path):
    torch.manual_seed(0)
    net = Refiner(TINY)
    path = tmp_path / "r.npz"
    weights.save(net, path, {"note": "test"})
    loaded, meta = weights.load(path)
    assert meta == {"note": "test"} and loaded.config == TINY
    for k, v in net.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[k], v)
    with pytest.raises(weights.WeightsError, match=r"refine\.train"):
        weights.load(tmp_path / "missing.npz")
    with pytest.raises(weights.WeightsError, match=r"not found: .*none\.npz"):
        DetectorConfig(kind="refined", refine_weights=str(tmp_path / "none.npz")).validate()
    (tmp_path / "r.json").write_text((tmp_path / "r.json").read_text().replace("paas-refiner", "paas-pillarnet"))
    with pytest.raises(weights.WeightsError, match="format"):
        weights.load(path)


def test_a_tiny_model_created_here_runs_in_the_detector(tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "tiny.npz"
    weights.save(Refiner(TINY), path)
    lidar = Lidar(LidarConfig(), None, seed=3)
    car = Boxes(*(np.array([v]) for v in (12.0, 3.0, 0.2, 4.5, 1.8, 1.5)), np.array([0]), np.array([0.7]))
    points = lidar.scan((0.0, 0.0, 0.0), car, ["car"], ["vehicle"]).points
    cfg = DetectorConfig(kind="refined", refine_weights=str(path), refine_threshold=0.0)
    out = detect(points, MOUNT, cfg)
    proposals, _ = classical(points, MOUNT, DetectorConfig())
    assert 1 <= len(out) <= len(proposals)
    for d in out:
        assert d.kind in ("vehicle", "pedestrian", "cyclist") and 0.0 <= d.confidence <= 1.0
        assert math.isfinite(d.x) and d.length > 0 and d.width > 0


@pytest.mark.parametrize(("x", "y", "yaw"), [(15.0, 0.0, 0.0), (25.0, -6.0, 0.6), (40.0, 8.0, 1.5)])
def test_shipped_refiner_finds_a_car_in_a_simulated_sweep(x, y, yaw):
    lidar = Lidar(LidarConfig(), None, seed=4)
    car = Boxes(*(np.array([v]) for v in (x, y, yaw, 4.5, 1.8, 1.5)), np.array([0]), np.array([0.7]))
    scan = lidar.scan((0.0, 0.0, 0.0), car, ["car"], ["vehicle"])
    found = [d for d in detect(scan.points, MOUNT, DetectorConfig(kind="refined")) if d.kind == "vehicle"]
    assert found, "no vehicle detected"
    best = max(found, key=lambda d: bev_iou((d.x, d.y, d.yaw, d.length, d.width), (x, y, yaw, 4.5, 1.8)))
    assert bev_iou((best.x, best.y, best.yaw, best.length, best.width), (x, y, yaw, 4.5, 1.8)) >= 0.5
    assert best.confidence > 0.3
