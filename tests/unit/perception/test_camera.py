"""The simulator's pinhole camera: projection equations, rendered lamps, image messages."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from schemas.camera import CameraImage, ImageError, decode_image
from schemas.perception import Extrinsics
from services.simulator.sensors.camera import (
    DARK,
    GREEN,
    HOUSING,
    LIT,
    OFF,
    RED,
    YELLOW,
    Camera,
    CameraConfig,
    LightSet,
    intrinsics,
)


def test_intrinsics_follow_the_field_of_view():
    K = intrinsics(1280, 720, 60.0)
    assert K[0, 0] == pytest.approx(640.0 / math.tan(math.radians(30.0)))
    assert K[1, 1] == K[0, 0]
    assert (K[0, 2], K[1, 2]) == (639.5, 359.5)


def _expected_pixel(p, pose, mount, K):
    """The pinhole equations written out: map -> body -> sensor -> optical -> pixel."""
    x, y, yaw = pose
    dx, dy, dz = p[0] - x, p[1] - y, p[2]
    bx, by = math.cos(yaw) * dx + math.sin(yaw) * dy, -math.sin(yaw) * dx + math.cos(yaw) * dy
    sx, sy, sz = bx - mount.x, by - mount.y, dz - mount.z
    c, s = math.cos(mount.yaw), math.sin(mount.yaw)
    sx, sy = c * sx + s * sy, -s * sx + c * sy
    X, Y, Z = -sy, -sz, sx
    return K[0, 0] * X / Z + K[0, 2], K[1, 1] * Y / Z + K[1, 2], Z


@pytest.mark.parametrize("mount_yaw", [0.0, 0.2])
def test_projection_matches_the_pinhole_equations(mount_yaw):
    mount = Extrinsics(x=1.2, y=0.3, z=1.5, yaw=mount_yaw)
    cam = Camera(CameraConfig(mount=mount))
    pose = (10.0, -4.0, 0.7)
    rng = np.random.default_rng(3)
    pts = np.column_stack(
        (
            10.0 + math.cos(0.7) * rng.uniform(5, 60, 20) - math.sin(0.7) * rng.uniform(-8, 8, 20),
            -4.0 + math.sin(0.7) * rng.uniform(5, 60, 20),
            rng.uniform(0, 6, 20),
        )
    )
    uv, z = cam.project(pts, pose)
    for k, p in enumerate(pts):
        u, v, zz = _expected_pixel(p, pose, mount, cam.K)
        assert uv[k, 0] == pytest.approx(u, abs=1e-6)
        assert uv[k, 1] == pytest.approx(v, abs=1e-6)
        assert z[k] == pytest.approx(zz, abs=1e-9)


def test_known_points_land_on_known_pixels():
    cam = Camera(CameraConfig(mount=Extrinsics(x=0.0, y=0.0, z=1.5)))
    K = cam.K
    # Straight ahead at the camera's height: the principal point; 2 m left at 20 m: fx * 2 / 20 left of it.
    uv, z = cam.project(np.array([[20.0, 0.0, 1.5], [20.0, 2.0, 1.5], [20.0, 0.0, 0.5]]), (0.0, 0.0, 0.0))
    assert uv[0] == pytest.approx([K[0, 2], K[1, 2]])
    assert uv[1] == pytest.approx([K[0, 2] - K[0, 0] * 0.1, K[1, 2]])
    assert uv[2] == pytest.approx([K[0, 2], K[1, 2] + K[1, 1] * 1.0 / 20.0])  # 1 m lower: further down
    assert z == pytest.approx([20.0, 20.0, 20.0])


def _lamp_pixels(cam, lx, ly, pose):
    g = HOUSING
    front = lx - (0.5 * g.depth + 0.01)  # facing -x (approach heading 0)
    pts = np.array([[front, ly, g.centre_z + dz] for dz in (g.lamp_spacing, 0.0, -g.lamp_spacing)])
    uv, _ = cam.project(pts, pose)
    return np.round(uv).astype(int)


@pytest.mark.parametrize("state", [RED, YELLOW, GREEN, OFF])
def test_rendered_frame_shows_the_lit_lamp_at_the_projected_signal(state):
    cam = Camera(CameraConfig())
    lights = LightSet(np.array([25.0]), np.array([-3.0]), np.array([0.0]), np.array([state], dtype=np.int8))
    pose = (0.0, 0.0, 0.0)
    img = cam.render(pose, lights=lights)
    uv = _lamp_pixels(cam, 25.0, -3.0, pose)
    for (u, v), lamp in zip(uv, (RED, YELLOW, GREEN), strict=True):
        want = LIT[lamp] if lamp == state else DARK[lamp]
        assert np.abs(img[v, u].astype(int) - np.array(want)).max() <= 2, (lamp, img[v, u], want)
    # Without the light the same pixels are sky.
    bare = cam.render(pose)
    assert not np.array_equal(bare[uv[0, 1], uv[0, 0]], img[uv[0, 1], uv[0, 0]])


def test_a_housing_facing_away_shows_no_lamp():
    cam = Camera(CameraConfig())
    lights = LightSet(np.array([25.0]), np.array([-3.0]), np.array([math.pi]), np.array([RED], dtype=np.int8))
    img = cam.render((0.0, 0.0, 0.0), lights=lights)
    reds = (img[:, :, 0] > 200) & (img[:, :, 1] < 80) & (img[:, :, 2] < 80)
    assert not reds.any()


def test_near_plane_clipping_of_a_wall_reaching_behind_the_camera():
    from services.simulator.sensors.lidar import Boxes

    cam = Camera(CameraConfig(width=320, height=180))
    # A wall on the left from 5 m behind the camera to 25 m ahead: its face is clipped at the near plane, and
    # a point of the face ahead images in the vehicle colour (shaded).
    b = Boxes(
        np.array([10.0]),
        np.array([3.0]),
        np.array([0.0]),
        np.array([30.0]),
        np.array([2.0]),
        np.array([5.0]),
        np.array([0]),
        np.array([0.5]),
    )
    pose = (0.0, 0.0, 0.0)
    img = cam.render(pose, b, ["vehicle"])
    for px in (8.0, 15.0):
        uv, _ = cam.project(np.array([[px, 2.0, 1.5]]), pose)
        u, v = uv[0]
        assert 0 <= u < 320 and 0 <= v < 180
        pix = img[round(v), round(u)].astype(int)
        assert pix[2] > pix[0] + 40 and pix[2] > pix[1] + 40, pix  # blue-ish vehicle, not sky/ground


def test_image_messages_round_trip():
    cam = Camera(CameraConfig(width=160, height=90))
    img = cam.render((0.0, 0.0, 0.0))
    raw = cam.image_message(img, session="s", tick=3, stamp=0.15, encoding="rgb8")
    wire = msgspec.msgpack.decode(msgspec.msgpack.encode(raw), type=CameraImage)
    assert np.array_equal(decode_image(wire), img)
    jpg = cam.image_message(img, session="s", tick=3, stamp=0.15)
    assert jpg.encoding == "jpeg" and len(jpg.data) < img.nbytes
    back = decode_image(jpg)
    assert back.shape == img.shape and np.abs(back.astype(int) - img).mean() < 3.0
    assert np.allclose(np.array(jpg.K).reshape(3, 3), cam.K)
    for bad in (
        msgspec.structs.replace(jpg, data=b"not a jpeg"),
        msgspec.structs.replace(jpg, width=161),
        msgspec.structs.replace(raw, data=raw.data[:-1]),
        msgspec.structs.replace(raw, K=[1.0] * 8),
        msgspec.structs.replace(raw, width=0),
    ):
        with pytest.raises(ImageError):
            decode_image(bad)


def test_config_is_validated():
    with pytest.raises(ValueError):
        Camera(CameraConfig(hfov_deg=0.0))
    with pytest.raises(ValueError):
        Camera(CameraConfig(encoding="png"))
