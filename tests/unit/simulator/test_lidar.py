"""The ray-cast LiDAR against analytic geometry: faces, ranges, ground rings, occlusion, noise, the wire."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from schemas.perception import Extrinsics, LidarSweep, PointsError, decode_points
from services.simulator.sensors.lidar import GROUND, STATIC, Boxes, Lidar, LidarConfig
from services.simulator.world.buildings import StaticBoxes

MOUNT_Z = 1.9


def exact(**kw) -> Lidar:
    return Lidar(LidarConfig(range_noise=0.0, dropout=0.0, **kw))


def boxes(*rows) -> Boxes:
    """rows of (x, y, yaw, length, width, height)."""
    a = np.array(rows, dtype=float).reshape(-1, 6)
    n = len(a)
    return Boxes(*(a[:, i] for i in range(6)), label=np.arange(n), reflectivity=np.full(n, 0.7))


def test_box_ahead_returns_its_front_face_at_the_analytic_range():
    lidar = exact()
    scan = lidar.scan((0.0, 0.0, 0.0), boxes((10.0, 0.0, 0.0, 4.0, 2.0, 1.5)))
    p = scan.points[scan.label == 0].astype(float)
    assert len(p) > 100
    # Only the face towards the sensor, x = 10 - 2 = 8, within its extent.
    np.testing.assert_allclose(p[:, 0], 8.0, atol=1e-4)
    assert np.abs(p[:, 1]).max() <= 1.0 + 1e-4
    z_ground = p[:, 2] + MOUNT_Z
    assert z_ground.min() >= -1e-4 and z_ground.max() <= 1.5 + 1e-4
    # Each return's range equals 8 / (cos(el) cos(az)) of its own ray.
    rng = np.linalg.norm(p[:, :3], axis=1)
    el = lidar.elevation[scan.ring[scan.label == 0]]
    az = np.arctan2(p[:, 1], p[:, 0])
    np.testing.assert_allclose(rng, 8.0 / (np.cos(el) * np.cos(az)), rtol=1e-5)
    # The face spans atan(1/8) either side: every column inside it on a channel that reaches it hits.
    cols = np.unique(np.round(az / lidar.d_az).astype(int))
    expected = 2 * int(math.atan(1.0 / 8.0) / lidar.d_az) + 1
    assert abs(len(cols) - expected) <= 1


def test_rotated_box_points_lie_on_its_surface_only():
    lidar = exact()
    cx, cy, yaw, L, W, H = 12.0, 5.0, 0.5, 4.6, 1.9, 1.6
    scan = lidar.scan((0.0, 0.0, 0.0), boxes((cx, cy, yaw, L, W, H)))
    p = scan.points[scan.label == 0].astype(float)
    assert len(p) > 50
    c, s = math.cos(yaw), math.sin(yaw)
    lx = c * (p[:, 0] - cx) + s * (p[:, 1] - cy)
    ly = -s * (p[:, 0] - cx) + c * (p[:, 1] - cy)
    lz = p[:, 2] + MOUNT_Z - H / 2
    norm = np.maximum.reduce([np.abs(lx) / (L / 2), np.abs(ly) / (W / 2), np.abs(lz) / (H / 2)])
    np.testing.assert_allclose(norm, 1.0, atol=1e-4)  # on the boundary, never inside or outside
    # The sensor (1.9 m) is above the roof (1.6 m): the roof is seen as well as the near faces.
    on_roof = np.abs(lz - H / 2) < 1e-4
    assert on_roof.any()


def test_ground_rings_at_the_distance_of_each_channels_elevation():
    lidar = exact()
    scan = lidar.scan((3.0, -2.0, 1.0), Boxes.empty())
    assert (scan.label == GROUND).all()
    np.testing.assert_allclose(scan.points[:, 2], -MOUNT_Z, atol=1e-5)
    r_h = np.hypot(scan.points[:, 0], scan.points[:, 1])
    el = lidar.elevation[scan.ring]
    np.testing.assert_allclose(r_h, MOUNT_Z / np.tan(-el), rtol=1e-5)
    # Channels reaching the ground within 70 m return all 1600 columns; those beyond or above it none.
    slant = MOUNT_Z / np.sin(-np.minimum(lidar.elevation, -1e-9))
    reaching = int((slant <= 70.0).sum())
    assert scan.count == reaching * 1600


def test_occluded_box_gets_no_points_and_reappears_when_moved_aside():
    lidar = exact()
    hidden = lidar.scan((0.0, 0.0, 0.0), boxes((10.0, 0.0, 0.0, 4.0, 2.0, 3.0), (20.0, 0.0, 0.0, 0.6, 0.6, 1.8)))
    assert (hidden.label == 0).sum() > 0 and (hidden.label == 1).sum() == 0
    seen = lidar.scan((0.0, 0.0, 0.0), boxes((10.0, 0.0, 0.0, 4.0, 2.0, 3.0), (20.0, 6.0, 0.0, 0.6, 0.6, 1.8)))
    assert (seen.label == 1).sum() > 5
    # And the ground behind the wall is shadowed: no ground return between x = 8 and x = 30 near y = 0.
    g = hidden.points[hidden.label == GROUND]
    shadow = (g[:, 0] > 8.5) & (np.abs(g[:, 1]) < 0.5)
    assert not shadow.any()


def test_mount_offset_and_yaw_shift_the_points_into_the_sensor_frame():
    lidar = exact(mount=Extrinsics(x=1.0, y=0.0, z=MOUNT_Z, yaw=math.pi / 2))
    # A box 10 m ahead of the body's centre is 9 m ahead of the sensor, i.e. on its -y axis (it looks left).
    scan = lidar.scan((0.0, 0.0, 0.0), boxes((10.0, 0.0, 0.0, 2.0, 2.0, 1.5)))
    p = scan.points[scan.label == 0]
    np.testing.assert_allclose(p[:, 1], -8.0, atol=1e-4)
    assert np.abs(p[:, 0]).max() <= 1.0 + 1e-4


def test_statics_are_cast_and_labelled_static():
    st = StaticBoxes(
        x=np.array([0.0, 500.0]),
        y=np.array([15.0, 0.0]),
        yaw=np.zeros(2),
        length=np.array([20.0, 5.0]),
        width=np.array([8.0, 5.0]),
        height=np.array([10.0, 10.0]),
        kind=np.zeros(2, dtype=np.int8),
    )
    lidar = Lidar(LidarConfig(range_noise=0.0, dropout=0.0), statics=st)
    scan = lidar.scan((0.0, 0.0, 0.0), Boxes.empty())
    p = scan.points[scan.label == STATIC]
    assert len(p) > 200
    np.testing.assert_allclose(p[:, 1], 11.0, atol=1e-4)  # the facade at y = 15 - 4


def test_noise_and_dropout_have_the_configured_statistics_and_are_seeded():
    cfg = LidarConfig(range_noise=0.05, dropout=0.1)
    exact_scan = exact().scan((0.0, 0.0, 0.0), Boxes.empty())
    a = Lidar(cfg, seed=3).scan((0.0, 0.0, 0.0), Boxes.empty())
    b = Lidar(cfg, seed=3).scan((0.0, 0.0, 0.0), Boxes.empty())
    np.testing.assert_array_equal(a.points, b.points)
    assert a.count / exact_scan.count == pytest.approx(0.9, abs=0.01)
    # Ground points: the range error along each ray is the noise.
    r = np.linalg.norm(a.points[:, :3].astype(float), axis=1)
    r0 = MOUNT_Z / np.sin(-lidar_elevation(a))
    err = r - r0
    assert abs(err.mean()) < 0.003 and err.std() == pytest.approx(0.05, rel=0.05)
    assert ((a.points[:, 3] >= 0) & (a.points[:, 3] <= 1)).all()


def lidar_elevation(scan):
    return Lidar(LidarConfig()).elevation[scan.ring]


def test_intensity_falls_with_incidence_and_range():
    lidar = exact()
    scan = lidar.scan((0.0, 0.0, 0.0), Boxes.empty())
    g = scan.points
    r = np.linalg.norm(g[:, :3], axis=1)
    near, far = g[r < 10, 3], g[r > 30, 3]
    assert near.mean() > 2 * far.mean()  # grazing incidence and attenuation far away


def test_sweep_message_round_trips_and_rejects_bad_points():
    lidar = Lidar(LidarConfig(), seed=0)
    scan = lidar.scan((0.0, 0.0, 0.0), boxes((10.0, 0.0, 0.0, 4.0, 2.0, 1.5)))
    msg = lidar.sweep_message(scan, session="s1", tick=20, stamp_end=1.0)
    assert msg.stamp_start == pytest.approx(0.9) and msg.count == scan.count
    wire = msgspec.msgpack.encode(msg)
    back = msgspec.msgpack.decode(wire, type=LidarSweep)
    np.testing.assert_array_equal(decode_points(back), scan.points)
    with pytest.raises(PointsError):
        decode_points(msgspec.structs.replace(back, count=back.count + 1))
    with pytest.raises(PointsError):
        decode_points(msgspec.structs.replace(back, points=back.points[:-3]))
    nan = np.full((1, 4), np.nan, dtype="<f4").tobytes()
    with pytest.raises(PointsError):
        decode_points(msgspec.structs.replace(back, count=1, points=nan))


def test_config_validation_rejects_unsupported_mounts():
    with pytest.raises(ValueError, match="yaw"):
        Lidar(LidarConfig(mount=Extrinsics(z=1.9, pitch=0.1)))
    with pytest.raises(ValueError, match="range"):
        Lidar(LidarConfig(min_range=80.0))
