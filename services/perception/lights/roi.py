"""Junction gating and the traffic-light region of interest (the paper's "red circle", section III-C).

The positions of traffic lights come from the OpenDRIVE map, not from the image: the recogniser only
has to tell the state of a light it already knows is there. Two steps, both pure geometry:

1. **Junction gating** (:class:`JunctionGate`): along the ego's route (the Route message: points and
   their lanes), every place where the route enters a junction is an *entry*: its connector lane, the
   lane before it (the approach) and the stop line (the connector's first point). A traffic-light
   signal guards an entry when its controlled lanes (``MapSignal.controlled_lanes``: CARLA puts the
   junction connectors there, standard maps the approach lanes) include the entry's connector or its
   approach lane. Only the next guarded entry ahead of the ego (within ``max_distance`` along the route)
   counts, so the lights of crossing roads and of other junctions in view are never read: the paper's
   gating against false positives.
2. **ROI** (:func:`housing_roi`): each head of each guarded light (the head at the signal position
   and its far-side repeater across the junction, both from the map:
   :func:`services.simulator.sensors.camera.signal_heads`), a box of the map's signal geometry
   (centre height, width, height; :class:`SignalModel`), is projected through the pinhole
   (schemas/camera.py: u = fx X / Z + cx, v = fy Y / Z + cy) with the ego pose given (ground truth or
   the localization estimate); the bounding rectangle of its 8 corners, grown by a margin that covers
   the pose error, is the crop the classifier reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from paas.maps import RoadMap
from paas.maps.model import LaneKey
from schemas.perception import Extrinsics
from services.simulator.sensors.camera import project, signal_heads, world_to_optical


@dataclass(frozen=True)
class SignalModel:
    """What the map tells about a traffic light's housing: it stands at the signal's (x, y) (m)."""

    centre_z: float = 3.4
    width: float = 0.40
    height: float = 1.05
    margin: float = 0.35  # ROI growth, fraction of the housing's projected size on each side
    margin_px: float = 3.0  # plus this many pixels on each side


@dataclass(frozen=True)
class Entry:
    """One place where the route enters a junction, with the traffic lights that guard it."""

    index: int  # route point of the entry
    s: float  # route arc length of the entry, m
    junction: str
    connector: str  # 'road:section:lane'
    approach: str
    stop_x: float  # map frame, m
    stop_y: float
    signals: tuple[int, ...]  # indices into JunctionGate.signals


class JunctionGate:
    """The route's signalised junction entries; :meth:`next_entry` picks the one ahead of the ego."""

    def __init__(self, roadmap: RoadMap, route_x, route_y, route_lanes: list[str], max_distance: float = 80.0):
        self.roadmap = roadmap
        self.max_distance = max_distance
        self.x = np.asarray(route_x, dtype=float)
        self.y = np.asarray(route_y, dtype=float)
        if len(self.x) != len(route_lanes) or len(self.x) < 2:
            raise ValueError("route needs >= 2 points with one lane name each")
        seg = np.hypot(np.diff(self.x), np.diff(self.y))
        self.s = np.concatenate(([0.0], np.cumsum(seg)))
        self.heading = np.arctan2(np.gradient(self.y), np.gradient(self.x))
        self.signals = [s for s in roadmap.signals if s.kind == "traffic_light"]
        self.heads = [[(x, y) for x, y, _ in signal_heads(roadmap, s)] for s in self.signals]
        """Per signal: map (x, y) of its heads (at the signal, and the far-side repeater across the junction)."""
        guards: dict[str, list[int]] = {}
        for k, sig in enumerate(self.signals):
            for key in sig.controlled_lanes:
                guards.setdefault(key.name, []).append(k)
        keys = [LaneKey.parse(n) if n else None for n in route_lanes]
        lanes = [roadmap.lanes.get(k) if k is not None else None for k in keys]
        inj = np.array([ln is not None and ln.in_junction for ln in lanes])
        entries: list[Entry] = []
        for i in np.flatnonzero(inj & ~np.concatenate(([False], inj[:-1]))):
            i = int(i)
            conn = route_lanes[i]
            approach = next((route_lanes[j] for j in range(i - 1, -1, -1) if route_lanes[j] != conn), "")
            sigs = tuple(dict.fromkeys(guards.get(conn, []) + guards.get(approach, [])))
            if not sigs:
                continue
            lane = lanes[i]
            assert lane is not None
            entries.append(
                Entry(i, float(self.s[i]), lane.junction, conn, approach, float(lane.x[0]), float(lane.y[0]), sigs)
            )
        self.entries = entries
        self._k = 0

    def locate(self, x: float, y: float) -> int:
        """Index of the route point nearest to (x, y), searched near the last one first."""
        k0, k1 = max(self._k - 40, 0), min(self._k + 200, len(self.x))
        d2 = (self.x[k0:k1] - x) ** 2 + (self.y[k0:k1] - y) ** 2
        k = k0 + int(np.argmin(d2))
        if d2[k - k0] > 25.0:
            k = int(np.argmin((self.x - x) ** 2 + (self.y - y) ** 2))
        self._k = k
        return k

    def next_entry(self, x: float, y: float) -> tuple[Entry | None, float]:
        """The next guarded entry ahead of the ego at (x, y) and the route distance to its stop line (m)."""
        k = self.locate(x, y)
        # Route s of the ego: its projection on the segment after (or before) the nearest point.
        s_ego = float(self.s[k])
        j = min(k, len(self.x) - 2)
        dx, dy = self.x[j + 1] - self.x[j], self.y[j + 1] - self.y[j]
        L2 = dx * dx + dy * dy
        if L2 > 0:
            s_ego = float(self.s[j]) + float(
                np.clip(((x - self.x[j]) * dx + (y - self.y[j]) * dy) / L2, -1, 1)
            ) * math.sqrt(L2)
        for e in self.entries:
            d = e.s - s_ego
            if d > -0.5:
                return (e, d) if d <= self.max_distance else (None, math.inf)
        return None, math.inf


def housing_corners(x: float, y: float, model: SignalModel) -> np.ndarray:
    """(8, 3) corners of an axis-aligned box that contains the housing whatever way it faces."""
    h = 0.5 * model.width * math.sqrt(2.0)
    zs = (model.centre_z - 0.5 * model.height, model.centre_z + 0.5 * model.height)
    return np.array([[x + sx * h, y + sy * h, z] for sx in (-1, 1) for sy in (-1, 1) for z in zs])


def housing_roi(
    x: float,
    y: float,
    pose: tuple[float, float, float],
    K: np.ndarray,
    mount: Extrinsics,
    width: int,
    height: int,
    model: SignalModel,
    near: float = 0.5,
) -> tuple[tuple[int, int, int, int] | None, float]:
    """Pixel ROI (u0, v0, u1, v1) (u1, v1 exclusive) of the housing at map (x, y), and its projected height (px).

    None when the housing is behind the camera or less than half of the grown rectangle lies in the image.
    """
    r, t = world_to_optical(mount, pose)
    uv, z = project(housing_corners(x, y, model), K, r, t)
    if (z <= near).any():
        return None, 0.0
    u0, v0 = uv.min(axis=0)
    u1, v1 = uv.max(axis=0)
    size_v = float(v1 - v0)
    gu = model.margin * (u1 - u0) + model.margin_px
    gv = model.margin * (v1 - v0) + model.margin_px
    u0, u1, v0, v1 = u0 - gu, u1 + gu, v0 - gv, v1 + gv
    area = (u1 - u0) * (v1 - v0)
    cu0, cu1 = max(u0, 0.0), min(u1, float(width))
    cv0, cv1 = max(v0, 0.0), min(v1, float(height))
    if cu1 <= cu0 or cv1 <= cv0 or (cu1 - cu0) * (cv1 - cv0) < 0.5 * area:
        return None, size_v
    return (math.floor(cu0), math.floor(cv0), math.ceil(cu1), math.ceil(cv1)), size_v


def to_body(px: float, py: float, pose: tuple[float, float, float]) -> tuple[float, float]:
    """A map point in the body frame of the pose (x, y, yaw): P_ego."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = px - x, py - y
    return c * dx + s * dy, -s * dx + c * dy
