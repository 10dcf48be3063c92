"""Camera contract v1: the simulator's front camera images and the perception service's traffic-light states.

Keys (schemas/keys.py): `session_camera` carries :class:`CameraImage` (the simulator's front RGB camera,
10 Hz), `session_light_observations` the per-frame :class:`LightObservations` of the traffic-light
recogniser: the paper's Z_ego = [P_ego, state] (section III-C) for the lights that control the ego's lane
at the next junction on its route.

Frames (schemas/FRAMES.md): the camera's **sensor** frame (x forward, y left, z up) sits at `extrinsics`
in the vehicle **body** frame; pixels follow the **camera optical** frame (x right, y down, z forward):
a point (X, Y, Z) in the optical frame images at u = fx X / Z + cx, v = fy Y / Z + cy with
K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (pixel centres at integer coordinates, u to the right, v down).

Pixel data of `CameraImage.data`: `encoding == "jpeg"`: a baseline JPEG file (3 channels, RGB after
decoding; OpenCV's `imdecode` returns BGR); `encoding == "rgb8"`: `height * width * 3` bytes, row-major,
R, G, B per pixel. On the wire `data` is a msgpack bin; the JSON Schema describes its JSON form (base64).
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from schemas.common import SCHEMA_VERSION, ErrorInfo, Status, Struct
from schemas.perception import Extrinsics, PoseSource

M = msgspec.Meta

ImageEncoding = Literal["jpeg", "rgb8"]
MAX_IMAGE_PIXELS = 3840 * 2160
"""Largest `width * height` a consumer must accept (4K)."""
LightClass = Literal["red", "yellow", "green", "off", "unknown"]
"""`unknown`: no classification (the light's region is outside the image or too small)."""


class CameraImage(Struct, kw_only=True):
    """One frame of a camera, on `.../sensors/camera` (see the module doc for the pixel layout)."""

    version: int = SCHEMA_VERSION
    session: str
    tick: Annotated[int, M(description="tick of the exposure")]
    stamp: Annotated[float, M(description="sim time of the exposure, s")]
    sensor: Annotated[str, M(description="camera name, e.g. 'camera_front'")] = "camera_front"
    frame: Literal["optical"] = "optical"
    extrinsics: Annotated[Extrinsics, M(description="the camera's sensor frame in the vehicle body frame")]
    width: Annotated[int, M(description="pixels")]
    height: Annotated[int, M(description="pixels")]
    K: Annotated[list[float], M(description="3x3 intrinsic matrix, row-major (fx, 0, cx, 0, fy, cy, 0, 0, 1), px")]
    encoding: ImageEncoding = "jpeg"
    data: Annotated[bytes, M(description="JPEG file or rgb8 pixels (see the module doc)")] = b""


class TrafficLightObservation(Struct, kw_only=True):
    """One traffic light that controls the ego's lane at the next junction: Z_ego = [P_ego, state]."""

    signal: Annotated[str, M(description="OpenDRIVE signal id")]
    junction: Annotated[str, M(description="OpenDRIVE junction id the light guards")]
    lane: Annotated[
        str, M(description="the route's junction connector lane behind the stop line, 'road:section:lane'")
    ] = ""
    state: LightClass
    confidence: Annotated[float, M(description="classifier probability of `state`, 0..1 (0 when unknown)")] = 0.0
    probabilities: Annotated[
        list[float], M(description="classifier probabilities of (red, yellow, green, off); empty when unknown")
    ] = []
    stop_x: Annotated[float, M(description="P_ego: the ego lane's stop line, body frame, forward, m")]
    stop_y: Annotated[float, M(description="P_ego: the ego lane's stop line, body frame, left, m")]
    stop_map_x: Annotated[float, M(description="the stop line in the map frame, m")]
    stop_map_y: Annotated[float, M(description="the stop line in the map frame, m")]
    distance: Annotated[float, M(description="along the route from the ego to the stop line, m")]
    roi: Annotated[
        list[float], M(description="region of interest (u0, v0, u1, v1), px; empty when outside the image")
    ] = []


class LightObservations(Struct, kw_only=True):
    """The traffic-light recogniser's output per camera frame, on `.../perception/lights`."""

    version: int = SCHEMA_VERSION
    session: str
    tick: int
    stamp: Annotated[float, M(description="the image's stamp, s")]
    frame: Literal["body"] = "body"
    pose_source: Annotated[PoseSource, M(description="which ego pose placed the map's signals in the image")] = (
        "ground_truth"
    )
    status: Annotated[Status, M(description="'error': the image was rejected (see error), no observations")] = "ok"
    error: ErrorInfo | None = None
    state: Annotated[
        LightClass,
        M(description="the ego's light at the next junction (most confident observation); 'off' when none governs"),
    ] = "off"
    confidence: Annotated[float, M(description="0..1")] = 0.0
    junction: Annotated[str, M(description="the next signalised junction on the route ('' when none ahead)")] = ""
    observations: list[TrafficLightObservation] = []
    latency: Annotated[float, M(description="wall time from image received to states out, s")] = 0.0


class ImageError(ValueError):
    """An image's data does not match its encoding, width and height (the consumer answers `invalid_value`)."""


def encode_image(rgb, encoding: str = "jpeg", quality: int = 90) -> bytes:
    """(H, W, 3) uint8 RGB -> the bytes of `CameraImage.data` for `encoding`."""
    import cv2
    import numpy as np

    arr = np.ascontiguousarray(rgb, dtype=np.uint8)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ImageError(f"image must have shape (H, W, 3), got {arr.shape}")
    if encoding == "rgb8":
        return arr.tobytes()
    if encoding == "jpeg":
        ok, buf = cv2.imencode(".jpg", arr[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        if not ok:
            raise ImageError("JPEG encoding failed")
        return buf.tobytes()
    raise ImageError(f"unknown encoding {encoding!r}")


def decode_image(msg: CameraImage):
    """The (height, width, 3) uint8 RGB array of an image; ImageError when data, size or encoding are wrong."""
    import cv2
    import numpy as np

    if not (msg.width > 0 and msg.height > 0 and msg.width * msg.height <= MAX_IMAGE_PIXELS):
        raise ImageError(f"size {msg.width}x{msg.height} outside 1..{MAX_IMAGE_PIXELS} pixels")
    if len(msg.K) != 9 or not all(np.isfinite(msg.K)):
        raise ImageError("K must be 9 finite numbers")
    if msg.encoding == "rgb8":
        if len(msg.data) != msg.width * msg.height * 3:
            raise ImageError(
                f"rgb8 data has {len(msg.data)} bytes, {msg.width}x{msg.height} needs {msg.width * msg.height * 3}"
            )
        return np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.width, 3)
    if msg.encoding == "jpeg":
        img = cv2.imdecode(np.frombuffer(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR) if msg.data else None
        if img is None:
            raise ImageError("data is not a decodable JPEG")
        if img.shape[:2] != (msg.height, msg.width):
            raise ImageError(f"JPEG is {img.shape[1]}x{img.shape[0]}, message says {msg.width}x{msg.height}")
        return np.ascontiguousarray(img[:, :, ::-1])
    raise ImageError(f"unknown encoding {msg.encoding!r}")
