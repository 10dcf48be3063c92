"""`paas render IN.mcap OUT.(png|gif|mp4)`: a bird's-eye view of a recording, like the paper's Fig. 5.

Draws the scene layers of services/recorder/scene.py with OpenCV, north up (map frame x right, y up),
centred on the ego: lane borders, the reference path as a black dotted line, actors as boxes with
their predicted paths in green, the candidates of the newest plan coloured by speed (blue stopping,
orange low, red high; rejected ones light grey), the chosen trajectory thick in the same colours,
the ego in purple, traffic lights by state. PNG: one frame (the last, or the one at `--time` s of sim
time); GIF (OpenCV's own animation writer, cv2.imwriteanimation: no Pillow needed; a small palette, so
colours are approximate) and MP4 (cv2.VideoWriter, mp4v): one frame every 1/fps s of sim time, so they
play at the recorded pace.
Candidates are recomputed with the local planner core only for the frames drawn (`--candidates`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from services.recorder.core import read_messages
from services.recorder.scene import (
    EGO_COLOR,
    LIDAR_COLOR,
    SPEED_COLORS,
    Cloud,
    Color,
    EgoPose,
    Layer,
    Polyline,
    SessionScene,
    local_candidates,
    recording_map,
)

BACKGROUND = (245, 245, 245)
DRAW_ORDER = (
    "map",
    "route",
    "lidar",
    "traffic_lights",
    "candidates",
    "reference_path",
    "predictions",
    "tracks",
    "actors",
    "trajectory",
)
FORMATS = (".png", ".gif", ".mp4")


@dataclasses.dataclass(frozen=True)
class View:
    """Pixels of the map frame: `scale` px/m, centred on (cx, cy) m, north up."""

    width: int
    height: int
    scale: float
    cx: float
    cy: float

    def px(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) map points (m) -> (N, 2) pixel coordinates (float)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        u = (xy[:, 0] - self.cx) * self.scale + self.width / 2.0
        v = self.height / 2.0 - (xy[:, 1] - self.cy) * self.scale
        return np.column_stack([u, v])


def bgr(color: Color | np.ndarray) -> tuple[int, int, int]:
    """RGBA 0..1 -> an opaque BGR 0..255, the alpha blended onto the background."""
    r, g, b, a = (float(c) for c in color)
    bg = np.array(BACKGROUND[::-1], dtype=float) / 255.0  # RGB
    rgb = a * np.array([r, g, b]) + (1.0 - a) * bg
    return tuple(round(255 * float(c)) for c in rgb[::-1])  # type: ignore[return-value]


def _thickness(width_m: float, scale: float, minimum: int = 1) -> int:
    return max(minimum, min(12, round(width_m * scale)))


def _draw_segments(img: np.ndarray, seg_px: np.ndarray, color, thickness: int, view: View) -> None:
    """Segments (K, 2, 2) px: only those touching the image, in one cv2.polylines call."""
    if not len(seg_px):
        return
    lo, hi = seg_px.min(axis=1), seg_px.max(axis=1)
    inside = (hi[:, 0] >= 0) & (lo[:, 0] < view.width) & (hi[:, 1] >= 0) & (lo[:, 1] < view.height)
    segs = np.round(seg_px[inside] * 16).astype(np.int32)  # 4 fractional bits (shift=4) for smooth lines
    if len(segs):
        cv2.polylines(img, list(segs), False, color, thickness, cv2.LINE_AA, shift=4)


def draw_line(img: np.ndarray, line: Polyline, view: View, *, min_thickness: int = 1) -> None:
    p = view.px(line.points)
    if len(p) < 2:
        return
    thickness = _thickness(line.width, view.scale, min_thickness)
    if line.segments:
        _draw_segments(img, p[: len(p) // 2 * 2].reshape(-1, 2, 2), bgr(line.color), thickness, view)
        return
    segs = np.stack([p[:-1], p[1:]], axis=1)
    if line.colors is None:
        _draw_segments(img, segs, bgr(line.color), thickness, view)
        return
    seg_colors = np.asarray(line.colors)[:-1]
    for color in np.unique(seg_colors, axis=0):  # one call per colour band (three at most)
        mask = np.all(seg_colors == color, axis=1)
        _draw_segments(img, segs[mask], bgr(color), thickness, view)


def box_corners(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    """(4, 2) corners of a box centred at (x, y) with heading `yaw`."""
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [length / 2.0, width / 2.0]
    return np.column_stack([x + local[:, 0] * c - local[:, 1] * s, y + local[:, 0] * s + local[:, 1] * c])


def draw_layer(img: np.ndarray, layer: Layer, view: View) -> None:
    min_thickness = 3 if layer.name == "trajectory" else 1
    if layer.name == "trajectory":  # a dark casing, so the chosen path stands out from the candidates
        for line in layer.lines:
            casing = dataclasses.replace(line, width=line.width + 2.5 / view.scale, colors=None, color=(0, 0, 0, 1))
            draw_line(img, casing, view, min_thickness=min_thickness + 2)
    for line in layer.lines:
        draw_line(img, line, view, min_thickness=min_thickness)
    for box in layer.boxes:
        pts = np.round(view.px(box_corners(box.x, box.y, box.yaw, box.length, box.width)) * 16).astype(np.int32)
        cv2.fillPoly(img, [pts], bgr(box.color), cv2.LINE_AA, shift=4)
        cv2.polylines(img, [pts], True, (40, 40, 40), 1, cv2.LINE_AA, shift=4)
    for disc in layer.discs:
        (u, v), r = view.px(np.array([disc.x, disc.y]))[0], max(3, round(disc.radius * view.scale))
        cv2.circle(img, (round(u), round(v)), r, bgr(disc.color), -1, cv2.LINE_AA)
        cv2.circle(img, (round(u), round(v)), r, (40, 40, 40), 1, cv2.LINE_AA)


def draw_points(img: np.ndarray, cloud: Cloud, view: View) -> None:
    """Map-frame points as single pixels (vectorised), LiDAR returns above 0.3 m only (not the road)."""
    xyz = np.asarray(cloud.xyz).reshape(-1, 3)
    uv = np.round(view.px(xyz[xyz[:, 2] > 0.3, :2])).astype(int)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < view.width) & (uv[:, 1] >= 0) & (uv[:, 1] < view.height)
    img[uv[inside, 1], uv[inside, 0]] = bgr(LIDAR_COLOR)


def draw_frame(layers: dict[str, Layer | Cloud], pose: EgoPose, view: View, caption: str = "") -> np.ndarray:
    """One BGR image of the current layers."""
    img = np.full((view.height, view.width, 3), BACKGROUND, np.uint8)
    for name in DRAW_ORDER:
        item = layers.get(name)
        if isinstance(item, Cloud):
            draw_points(img, item, view)
        elif item is not None:
            draw_layer(img, item, view)
    if caption:
        cv2.putText(img, caption, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (20, 20, 20), 1, cv2.LINE_AA)
    legend = [("stopping", 0), ("low speed", 1), ("high speed", 2)]
    for i, (text, band) in enumerate(legend):
        y = view.height - 14 - 20 * (len(legend) - 1 - i)
        cv2.line(img, (10, y), (40, y), bgr(SPEED_COLORS[band]), 3, cv2.LINE_AA)
        cv2.putText(img, text, (48, y + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (20, 20, 20), 1, cv2.LINE_AA)
    cv2.rectangle(img, (view.width - 120, view.height - 24), (view.width - 100, view.height - 12), bgr(EGO_COLOR), -1)
    cv2.putText(
        img, "ego", (view.width - 94, view.height - 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (20, 20, 20), 1, cv2.LINE_AA
    )
    return img


@dataclasses.dataclass(frozen=True)
class Frame:
    image: np.ndarray
    pose: EgoPose
    view: View


def frames(
    src: str | Path,
    *,
    every: float | None,
    at: float | None = None,
    size: tuple[int, int] = (960, 720),
    scale: float = 8.0,
    candidates: str = "replan",
    map_path: str | Path | None = None,
) -> Iterator[Frame]:
    """Frames of a recording: one per `every` s of sim time, or (every=None) only the last, or the one at `at` s."""
    scene = SessionScene(
        candidates=local_candidates() if candidates == "replan" else None,
        map_xodr=recording_map(src, map_path),
        lazy=True,
        rejected=True,
    )
    layers: dict[str, Layer | Cloud] = {}
    pose: EgoPose | None = None
    next_t = None

    def render() -> Frame:
        assert pose is not None
        cand = scene.candidates_now()
        if cand is not None:
            layers["candidates"] = cand
        view = View(size[0], size[1], scale, pose.x, pose.y)
        reply = scene.last_reply
        mode = (reply.mode or reply.status) if reply is not None else ""
        caption = f"t = {pose.sim_stamp:6.2f} s   ego {pose.v:4.1f} m/s   {mode}"
        return Frame(draw_frame(layers, pose, view, caption), pose, view)

    due = False  # the current state is a frame to draw (drawn once the tick's plan is in: at the next tick)
    for _schema, channel, message in read_messages(src):
        items = scene.feed(channel.topic, message.data, message.log_time)
        new_pose = next((i for i in items if isinstance(i, EgoPose)), None)
        if new_pose is not None and pose is not None:
            if at is not None and new_pose.sim_stamp > at + 1e-9:
                yield render()  # the state at `at`: everything before the first later tick
                return
            if due:
                yield render()
        for item in items:
            if isinstance(item, Layer | Cloud):
                layers[item.name] = item
            elif isinstance(item, EgoPose):
                pose = item
        if new_pose is not None and every is not None:
            next_t = new_pose.sim_stamp if next_t is None else next_t
            due = new_pose.sim_stamp + 1e-9 >= next_t
            while next_t <= new_pose.sim_stamp + 1e-9:
                next_t += every
    if pose is not None and (due or every is None):
        yield render()


def render_file(
    src: str | Path,
    dst: str | Path,
    *,
    time: float | None = None,
    fps: float = 10.0,
    size: tuple[int, int] = (960, 720),
    scale: float = 8.0,
    candidates: str = "replan",
    map_path: str | Path | None = None,
) -> int:
    """Render `src` into `dst` (.png, .gif or .mp4); returns the number of frames written."""
    ext = Path(dst).suffix.lower()
    if ext not in FORMATS:
        raise ValueError(f"unknown output format {ext!r}: one of {', '.join(FORMATS)}")
    kw = dict(size=size, scale=scale, candidates=candidates, map_path=map_path)
    if ext == ".png":
        images = [f.image for f in frames(src, every=None, at=time, **kw)]
        if not images:
            raise ValueError(f"{src} has no ground truth to draw")
        if not cv2.imwrite(str(dst), images[-1]):
            raise OSError(f"could not write {dst}")
        return 1
    if ext == ".mp4":
        writer = cv2.VideoWriter(str(dst), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
        if not writer.isOpened():
            raise OSError(f"OpenCV cannot write {dst} (no mp4v encoder)")
        n = 0
        try:
            for f in frames(src, every=1.0 / fps, **kw):
                writer.write(f.image)
                n += 1
        finally:
            writer.release()
        return n
    animation = cv2.Animation()
    animation.frames = [f.image for f in frames(src, every=1.0 / fps, **kw)]
    animation.durations = [round(1000.0 / fps)] * len(animation.frames)
    # GIF quality 1: a small shared palette without dithering, ~20x smaller than the default (colours approximate)
    if not animation.frames or not cv2.imwriteanimation(str(dst), animation, [cv2.IMWRITE_GIF_QUALITY, 1]):
        raise OSError(f"could not write {dst}")
    return len(animation.frames)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `render`."""
    p = subparsers.add_parser("render", help="bird's-eye view of a recording (PNG frame, GIF or MP4)")
    p.add_argument("input", metavar="IN.mcap", help="recording of `paas record`")
    p.add_argument("output", metavar="OUT.(png|gif|mp4)", help="image or video to write")
    p.add_argument("--time", type=float, help="PNG: the frame at this sim time, s (default: the last)")
    p.add_argument("--fps", type=float, default=10.0, help="GIF/MP4: frames per second of sim time (default 10)")
    p.add_argument("--size", default="960x720", help="image size WxH, px (default 960x720)")
    p.add_argument("--scale", type=float, default=8.0, help="pixels per metre (default 8)")
    p.add_argument(
        "--candidates",
        choices=("replan", "recorded"),
        default="replan",
        help="replan: recompute the drawn frames' candidates with the local planner (default)",
    )
    p.add_argument("--map", dest="map_path", help="OpenDRIVE file, when the recording has no map")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"paas render: --size {args.size!r}: expected WxH, e.g. 960x720", file=sys.stderr)
        return 2
    if not Path(args.input).is_file():
        print(f"paas render: no such file {args.input}", file=sys.stderr)
        return 2
    try:
        n = render_file(
            args.input,
            args.output,
            time=args.time,
            fps=args.fps,
            size=(w, h),
            scale=args.scale,
            candidates=args.candidates,
            map_path=args.map_path,
        )
    except (ValueError, OSError) as exc:
        print(f"paas render: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.output} ({n} frame{'s' * (n != 1)})")
    return 0
