"""Session messages -> a viewer-neutral scene (polylines, boxes, discs, ego pose, points), without Zenoh.

One `SessionScene` is fed the messages of a session in order (from a recording or live from the bus)
and answers, per message, the scene layers that message changed. The Foxglove converter
(services/recorder/foxglove_scene.py, used by `paas export foxglove` and the live `paas foxglove`
bridge) and the bird's-eye renderer (`paas render`) draw these layers; nothing here knows either.

Layers (one per message kind, so each viewer channel updates at its source's rate):
  map              lane borders (sidewalks included) and dashed driving-lane centrelines, once;
  route            the global route (Route), once;
  actors           the ego and every actor as boxes, per GroundTruth;
  traffic_lights   signal discs and stop lines coloured by state, per GroundTruth;
  predictions      predicted paths (PredictionSet, else the plan request's obstacle hypotheses);
  reference_path   the planner's reference path, dotted (paper Fig. 5: black dotted), per PlanRequest;
  candidates       sampled candidates of a PlanReply (returned by the planner, or recomputed with the
                   local planner core when asked), feasible ones coloured by speed, rejected ones grey;
  trajectory       the chosen trajectory, coloured by speed, per PlanReply;
  tracks           the perception service's tracked objects (TrackedObjects, map frame) as boxes;
  lidar            a LiDAR sweep (LidarSweep) as map-frame points: sensor frame -> body frame by the
                   sweep's extrinsics (R = Rz(yaw) Ry(pitch) Rx(roll)), body -> map by the ground-truth ego
                   pose of the sweep's tick (the newest one before it when that tick is missing).
Speed colours follow the paper's Fig. 5 caption: blue = stopping speed (< STOP_SPEED), orange = low
speed (< LOW_SPEED), red = high speed. Positions are in the map frame (schemas/FRAMES.md), metres.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from schemas.perception import LidarSweep, PointsError, TrackedObjects, decode_points
from schemas.planner import CandidateInfo, PlanReply, PlanRequest
from schemas.session import GroundTruth, MapReply, PredictionSet, Route
from services.recorder.core import message_type_of

Color = tuple[float, float, float, float]
"""RGBA, each 0..1."""

STOP_SPEED = 0.5
"""m/s: below it a trajectory point is drawn blue ('stopping speed')."""
LOW_SPEED = 5.0
"""m/s: below it (and above STOP_SPEED) orange ('low speed'); red above."""

BLUE: Color = (0.12, 0.35, 1.0, 1.0)
ORANGE: Color = (1.0, 0.55, 0.0, 1.0)
RED: Color = (0.9, 0.05, 0.05, 1.0)
SPEED_COLORS = np.array([BLUE, ORANGE, RED])

EGO_COLOR: Color = (0.55, 0.15, 0.85, 1.0)
ACTOR_COLOR: Color = (0.15, 0.45, 1.0, 0.9)
PEDESTRIAN_COLOR: Color = (0.0, 0.75, 0.95, 0.9)
STATIC_COLOR: Color = (0.45, 0.45, 0.55, 0.9)
PREDICTION_COLOR: Color = (0.1, 0.75, 0.2, 1.0)
REFERENCE_COLOR: Color = (0.0, 0.0, 0.0, 1.0)
ROUTE_COLOR: Color = (0.3, 0.3, 0.3, 0.35)
LANE_BORDER_COLOR: Color = (0.55, 0.55, 0.55, 1.0)
CENTRELINE_COLOR: Color = (0.78, 0.78, 0.78, 1.0)
REJECTED_COLOR: Color = (0.6, 0.6, 0.6, 0.25)
LIGHT_COLORS: dict[str, Color] = {
    "red": (0.95, 0.1, 0.1, 1.0),
    "yellow": (1.0, 0.85, 0.0, 1.0),
    "green": (0.1, 0.85, 0.2, 1.0),
    "off": (0.4, 0.4, 0.4, 1.0),
}

LAYERS = (
    "map",
    "route",
    "actors",
    "traffic_lights",
    "predictions",
    "reference_path",
    "candidates",
    "trajectory",
    "tracks",
)
TRACK_COLOR: Color = (0.0, 0.6, 0.55, 0.6)
LIDAR_COLOR: Color = (0.25, 0.25, 0.3, 1.0)

CandidateSource = Callable[[PlanRequest], list[CandidateInfo]]


def speed_colors(v: np.ndarray) -> np.ndarray:
    """(N, 4) RGBA of speeds `v` (m/s): blue below STOP_SPEED, orange below LOW_SPEED, red above."""
    band = np.digitize(np.asarray(v, dtype=float), [STOP_SPEED, LOW_SPEED])
    return SPEED_COLORS[band]


def dashes(points: np.ndarray, on: float = 1.0, off: float = 1.0) -> np.ndarray:
    """Segments (2K, 2) of a dashed copy of polyline `points` (N, 2): `on` m drawn, `off` m skipped."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return np.empty((0, 2))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    starts = np.arange(0.0, s[-1], on + off)
    ends = np.minimum(starts + on, s[-1])
    keep = ends > starts
    a = np.column_stack([np.interp(starts[keep], s, p[:, 0]), np.interp(starts[keep], s, p[:, 1])])
    b = np.column_stack([np.interp(ends[keep], s, p[:, 0]), np.interp(ends[keep], s, p[:, 1])])
    return np.stack([a, b], axis=1).reshape(-1, 2)


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """Segments (2(N-1), 2) joining consecutive points of a polyline (N, 2), for one line-list draw."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return np.empty((0, 2))
    return np.stack([p[:-1], p[1:]], axis=1).reshape(-1, 2)


@dataclasses.dataclass(frozen=True)
class Polyline:
    """A line in the map frame: a strip through `points` (N, 2) or, with `segments`, point pairs."""

    id: str
    points: np.ndarray
    width: float
    """m"""
    color: Color = (1.0, 1.0, 1.0, 1.0)
    colors: np.ndarray | None = None
    """(N, 4) RGBA per point, or None for `color`."""
    segments: bool = False


@dataclasses.dataclass(frozen=True)
class Box:
    """A box: centre x, y (m), yaw (rad), size (m)."""

    id: str
    x: float
    y: float
    yaw: float
    length: float
    width: float
    height: float
    color: Color
    label: str = ""


@dataclasses.dataclass(frozen=True)
class Disc:
    """A marker disc at (x, y) of `radius` m."""

    id: str
    x: float
    y: float
    radius: float
    color: Color


@dataclasses.dataclass(frozen=True)
class Layer:
    """What one layer shows from `stamp_ns` (log time, ns) on; it replaces the layer's previous content."""

    name: str
    stamp_ns: int
    lines: list[Polyline] = dataclasses.field(default_factory=list)
    boxes: list[Box] = dataclasses.field(default_factory=list)
    discs: list[Disc] = dataclasses.field(default_factory=list)


@dataclasses.dataclass(frozen=True)
class EgoPose:
    """The ego's pose at `stamp_ns` (a `map` -> `ego` transform for viewers that follow it)."""

    stamp_ns: int
    x: float
    y: float
    yaw: float
    v: float = 0.0
    sim_stamp: float = 0.0
    """the GroundTruth's own stamp, sim time, s"""


@dataclasses.dataclass(frozen=True)
class Cloud:
    """3-D points (N, 3) in the map frame, e.g. a LiDAR sweep, with an intensity (N,) each."""

    name: str
    stamp_ns: int
    xyz: np.ndarray
    intensity: np.ndarray | None = None


def rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """3x3 rotation Rz(yaw) Ry(pitch) Rx(roll) (intrinsic z-y'-x'', the usual vehicle convention)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def sweep_to_map(points: np.ndarray, extrinsics: Any, ego_x: float, ego_y: float, ego_yaw: float) -> np.ndarray:
    """(N, 3) sensor-frame points -> map frame: through the body frame (box centre on the ground, x forward)."""
    e = extrinsics
    body = points[:, :3] @ rotation(e.roll, e.pitch, e.yaw).T + np.array([e.x, e.y, e.z])
    return body @ rotation(0.0, 0.0, ego_yaw).T + np.array([ego_x, ego_y, 0.0])


Item = Layer | EgoPose | Cloud


def map_layer(xodr: str, stamp_ns: int = 0, *, step: float = 1.0) -> Layer:
    """Lane borders (one line list) and dashed driving-lane centrelines of an OpenDRIVE map."""
    from paas.maps.lanes import sample_road
    from paas.maps.model import DRIVABLE_LANE_TYPES
    from paas.maps.parser import parse_xodr

    odr = parse_xodr(xodr)
    lanes = [lane for road in odr.roads.values() for lane in sample_road(road, step)]
    borders = [polyline_segments(b) for lane in lanes for b in (lane.left_boundary, lane.right_boundary)]
    centres = [
        dashes(np.column_stack([lane.x, lane.y]), 1.5, 2.5) for lane in lanes if lane.type in DRIVABLE_LANE_TYPES
    ]
    lines = [
        Polyline("lane_borders", np.concatenate(borders or [np.empty((0, 2))]), 0.12, LANE_BORDER_COLOR, segments=True),
        Polyline("centrelines", np.concatenate(centres or [np.empty((0, 2))]), 0.08, CENTRELINE_COLOR, segments=True),
    ]
    return Layer("map", stamp_ns, lines=lines)


def _actor_color(kind: str) -> Color:
    return {"pedestrian": PEDESTRIAN_COLOR, "cyclist": PEDESTRIAN_COLOR, "static": STATIC_COLOR}.get(kind, ACTOR_COLOR)


def actors_layer(gt: GroundTruth, stamp_ns: int) -> Layer:
    e = gt.ego
    boxes = [Box("ego", e.x, e.y, e.yaw, e.length, e.width, 1.5, EGO_COLOR, f"ego {e.v:.1f} m/s")]
    boxes += [
        Box(str(a.id), a.x, a.y, a.yaw, a.length, a.width, a.height, _actor_color(a.kind), f"{a.id} {a.v:.1f} m/s")
        for a in gt.actors
    ]
    return Layer("actors", stamp_ns, boxes=boxes)


def lights_layer(gt: GroundTruth, stamp_ns: int) -> Layer:
    discs, lines = [], []
    for light in gt.traffic_lights:
        color = LIGHT_COLORS.get(light.state, LIGHT_COLORS["off"])
        discs.append(Disc(str(light.id), light.x, light.y, 0.6, color))
        if light.stop_x:
            pts = np.column_stack([light.stop_x, light.stop_y])
            lines.append(Polyline(f"stop-{light.id}", pts if len(pts) > 1 else np.repeat(pts, 2, 0), 0.4, color))
    return Layer("traffic_lights", stamp_ns, lines=lines, discs=discs)


def _prediction_lines(objects: Iterable[tuple[str, list[Any]]]) -> list[Polyline]:
    lines = []
    for oid, hypotheses in objects:
        for i, h in enumerate(hypotheses):
            if len(h.x) < 2:
                continue
            alpha = float(np.clip(0.35 + 0.65 * h.probability, 0.0, 1.0))
            color = (*PREDICTION_COLOR[:3], alpha)
            lines.append(Polyline(f"{oid}/{i}", np.column_stack([h.x, h.y]), 0.15, color))
    return lines


def reply_lines(
    reply: PlanReply, candidates: list[CandidateInfo] | None, *, rejected: bool = True
) -> tuple[list[Polyline], list[Polyline]]:
    """(candidate lines, chosen-trajectory lines) of one reply; `rejected`: also the infeasible candidates."""
    cand_lines = []
    for i, c in enumerate(candidates or []):
        if len(c.x) < 2 or not (c.feasible or rejected):
            continue
        pts = np.column_stack([c.x, c.y])
        if c.feasible:
            cand_lines.append(Polyline(f"c{i}", pts, 0.06, colors=speed_colors(np.asarray(c.v))))
        else:
            cand_lines.append(Polyline(f"c{i}", pts, 0.03, REJECTED_COLOR))
    # rejected first, so feasible candidates are drawn on top
    cand_lines.sort(key=lambda line: line.colors is not None)
    chosen = []
    t = reply.trajectory
    if t is not None and len(t.x) >= 2:
        chosen.append(Polyline("chosen", np.column_stack([t.x, t.y]), 0.35, colors=speed_colors(np.asarray(t.v))))
    return cand_lines, chosen


def local_candidates() -> CandidateSource:
    """Candidates recomputed by the local planner core (services.planner.core) for a recorded request.

    The pipeline does not ask the planner for candidates (they are ~1 MB per reply); the planner is
    deterministic for a given request, so re-planning the recorded request shows the candidate set.
    """
    from services.planner.core.planner import Planner

    planner = Planner()

    def source(request: PlanRequest) -> list[CandidateInfo]:
        req = msgspec.structs.replace(request, options=msgspec.structs.replace(request.options, return_candidates=True))
        return planner.plan(req).candidates or []

    return source


class SessionScene:
    """Turns a session's messages, in order, into scene items; keeps what later messages need.

    `candidates`: where replies without candidates get theirs (e.g. `local_candidates()`); None shows
    only candidates that the replies carry. `lazy`: replies give no `candidates` layer; call
    `candidates_now()` for the newest reply's (computed once, only when asked: for renderers).
    `rejected`: show infeasible candidates too (grey; ~30x the feasible ones' data).
    """

    def __init__(
        self,
        *,
        candidates: CandidateSource | None = None,
        map_xodr: str | None = None,
        lazy: bool = False,
        rejected: bool = False,
    ) -> None:
        self._candidates = candidates
        self._rejected = rejected
        self._lazy = lazy
        self._pending: tuple[PlanReply, PlanRequest | None, int] | None = None
        self._lazy_layer: Layer | None = None
        self.last_reply: PlanReply | None = None
        self._poses: dict[int, tuple[float, float, float]] = {}
        self._requests: dict[str, PlanRequest] = {}
        self._have_prediction_set = False
        self.map_shown = False
        self._pending_map = map_xodr
        self.decode_errors = 0

    def feed(self, key: str, payload: bytes, stamp_ns: int) -> list[Item]:
        """Scene items changed by one message on `key` (empty for messages that draw nothing)."""
        known = message_type_of(key)
        items: list[Item] = []
        if self._pending_map is not None:
            items.append(map_layer(self._pending_map, stamp_ns))
            self._pending_map, self.map_shown = None, True
        if known is None:
            return items
        try:
            message = msgspec.msgpack.decode(payload, type=known[1])
        except (msgspec.DecodeError, msgspec.ValidationError):
            self.decode_errors += 1
            return items
        return items + self.feed_message(message, stamp_ns)

    def feed_message(self, message: Any, stamp_ns: int) -> list[Item]:
        """Scene items of one decoded message."""
        if isinstance(message, GroundTruth):
            e = message.ego
            pose = EgoPose(stamp_ns, e.x, e.y, e.yaw, e.v, message.stamp)
            self._poses[message.tick] = (e.x, e.y, e.yaw)
            if len(self._poses) > 64:
                self._poses.pop(next(iter(self._poses)))
            return [pose, actors_layer(message, stamp_ns), lights_layer(message, stamp_ns)]
        if isinstance(message, MapReply):
            if self.map_shown or message.status != "ok" or not message.xodr:
                return []
            self.map_shown = True
            return [map_layer(message.xodr, stamp_ns)]
        if isinstance(message, Route):
            pts = np.column_stack([message.x, message.y]) if message.x else np.empty((0, 2))
            return [Layer("route", stamp_ns, lines=[Polyline("route", pts, 0.6, ROUTE_COLOR)])]
        if isinstance(message, PredictionSet):
            self._have_prediction_set = True
            objects = [(o.id, o.predictions) for o in message.objects]
            return [Layer("predictions", stamp_ns, lines=_prediction_lines(objects))]
        if isinstance(message, PlanRequest):
            return self._request(message, stamp_ns)
        if isinstance(message, PlanReply):
            return self._reply(message, stamp_ns)
        if isinstance(message, LidarSweep):
            return self._sweep(message, stamp_ns)
        if isinstance(message, TrackedObjects):
            boxes = [
                Box(o.id, o.x, o.y, o.yaw, o.length, o.width, o.height, TRACK_COLOR, o.id) for o in message.objects
            ]
            return [Layer("tracks", stamp_ns, boxes=boxes)]
        return []

    def _sweep(self, sweep: LidarSweep, stamp_ns: int) -> list[Item]:
        try:
            points = decode_points(sweep)
        except PointsError:
            self.decode_errors += 1
            return []
        pose = self._poses.get(sweep.tick)
        if pose is None:
            earlier = [t for t in self._poses if t <= sweep.tick]
            if not earlier:
                return []
            pose = self._poses[max(earlier)]
        xyz = sweep_to_map(points.astype(float), sweep.extrinsics, *pose)
        return [Cloud("lidar", stamp_ns, xyz, points[:, 3].astype(float))]

    def _request(self, req: PlanRequest, stamp_ns: int) -> list[Item]:
        if self._candidates is not None:
            self._requests[req.request_id] = req
            if len(self._requests) > 64:  # replies come right after their request; keep a few
                self._requests.pop(next(iter(self._requests)))
        ref = np.column_stack([req.reference_path.x, req.reference_path.y])
        items: list[Item] = [
            Layer(
                "reference_path",
                stamp_ns,
                lines=[Polyline("reference", dashes(ref, 0.6, 0.9), 0.12, REFERENCE_COLOR, segments=True)],
            )
        ]
        if not self._have_prediction_set:
            objects = [(str(o.id), o.predictions) for o in req.obstacles]
            items.append(Layer("predictions", stamp_ns, lines=_prediction_lines(objects)))
        return items

    def candidates_now(self) -> Layer | None:
        """The candidates layer of the newest reply (lazy mode), computing its candidates if needed."""
        if self._pending is not None:
            reply, req, stamp_ns = self._pending
            candidates = reply.candidates
            if candidates is None and req is not None and self._candidates is not None:
                candidates = self._candidates(req)
            lines = reply_lines(reply, candidates, rejected=self._rejected)[0]
            self._lazy_layer = Layer("candidates", stamp_ns, lines=lines)
            self._pending = None
        return self._lazy_layer

    def _reply(self, reply: PlanReply, stamp_ns: int) -> list[Item]:
        self.last_reply = reply
        if self._lazy:
            self._pending = (reply, self._requests.pop(reply.request_id, None), stamp_ns)
            return [Layer("trajectory", stamp_ns, lines=reply_lines(reply, None)[1])]
        candidates = reply.candidates
        if candidates is None and self._candidates is not None:
            req = self._requests.pop(reply.request_id, None)
            candidates = self._candidates(req) if req is not None else None
        cand_lines, chosen = reply_lines(reply, candidates, rejected=self._rejected)
        return [Layer("candidates", stamp_ns, lines=cand_lines), Layer("trajectory", stamp_ns, lines=chosen)]


def layers_named(items: Iterable[Item], name: str) -> list[Layer]:
    return [i for i in items if isinstance(i, Layer) and i.name == name]


def recording_map(path: str | Path, map_path: str | Path | None = None) -> str | None:
    """The OpenDRIVE text a SessionScene needs besides a recording: None when the recording holds the map.

    Else `map_path`, else the recorded Route's town from paas.maps.towns (when that file is here).
    """
    from paas.maps.towns import town_path
    from services.recorder.core import read_messages

    if map_path is not None:
        return Path(map_path).read_text()
    town = None
    for _schema, channel, message in read_messages(path):
        known = message_type_of(channel.topic)
        if known is not None and known[1] is MapReply:
            return None
        if town is None and known is not None and known[1] is Route:
            with contextlib.suppress(msgspec.DecodeError, msgspec.ValidationError):
                town = msgspec.msgpack.decode(message.data, type=Route).town
    if town:
        p = town_path(town)
        if p.is_file():
            return p.read_text()
    return None
