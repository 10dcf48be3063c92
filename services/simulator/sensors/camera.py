"""A front RGB pinhole camera rendered with OpenCV from the world's true state (rasterised, no ray tracing).

Model: the ideal pinhole (Hartley & Zisserman, Multiple View Geometry, eq. 6.1): with the horizontal field
of view `hfov`, fx = fy = (W / 2) / tan(hfov / 2), cx = (W - 1) / 2, cy = (H - 1) / 2, and a point
(X, Y, Z) of the camera optical frame (x right, y down, z forward; schemas/FRAMES.md) images at
u = fx X / Z + cx, v = fy Y / Z + cy. The camera's sensor frame (x forward, y left, z up) sits at `mount`
in the vehicle body frame (roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)); the body stands on flat
ground (z = 0) at the ego pose (x, y, yaw). CARLA's default RGB camera is 800 x 600 at 90 deg; the
issue's default is 1280 x 720 at 60 deg, 10 Hz.

A frame is painted back to front (painter's algorithm), everything vectorised per layer:

1. a precomputed background: sky gradient above the horizon, grass-grey ground below;
2. the map's lanes near the camera as ground quads (sidewalks, then driving lanes; consecutive centreline
   samples every ~2 m), then the borders of driving lanes outside junctions as white lines;
3. boxes far to near: roadside buildings and poles (:mod:`services.simulator.world.buildings`), the NPC
   vehicles and pedestrians, and a pole + housing per traffic light; each visible face (back faces culled)
   is filled with the box colour shaded by the face's direction (a fixed sun);
4. on each traffic-light housing's front face, three lamps (red top, yellow, green bottom): the one of
   the light's current state lit, the others dark; "off" leaves all three dark. Each light has two heads
   (:func:`signal_heads`): one at its OpenDRIVE signal position beside the stop line and a far-side
   repeater across the junction, so a car waiting at the line still sees its light.

Polygons crossing the near plane are clipped in 3D (Sutherland & Hodgman 1974) before projection.
The housing geometry (:data:`HOUSING`) stands at the head positions, facing the approach it controls;
perception finds the heads from the same map (it knows the map, not the state).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field

import cv2
import numpy as np

from paas.maps import RoadMap
from schemas.camera import CameraImage, encode_image
from schemas.perception import Extrinsics
from services.simulator.world.buildings import BUILDING, StaticBoxes

GREEN, YELLOW, RED, OFF = 0, 1, 2, 3  # the state codes of services.simulator.world.lights


@dataclass(frozen=True)
class HousingGeometry:
    """A traffic light on its pole at the signal position (m): housing centre height, size, lamp layout."""

    centre_z: float = 3.4
    width: float = 0.40  # across the face
    depth: float = 0.35
    height: float = 1.05
    lamp_radius: float = 0.12
    lamp_spacing: float = 0.32  # vertical distance between lamp centres
    pole_side: float = 0.18


HOUSING = HousingGeometry()

LAMP_ORDER = (RED, YELLOW, GREEN)  # top to bottom
LIT = {RED: (255, 35, 25), YELLOW: (255, 190, 0), GREEN: (30, 235, 110)}
DARK = {RED: (70, 22, 20), YELLOW: (70, 60, 15), GREEN: (15, 60, 30)}

SKY_TOP, SKY_HORIZON = np.array([95, 145, 215]), np.array([190, 215, 240])
GROUND = (96, 112, 84)
ROAD = (82, 82, 86)
SIDEWALK = (150, 146, 140)
MARKING = (230, 230, 225)
COLOURS = {
    "building": (176, 160, 140),
    "pole": (110, 110, 115),
    "vehicle": (40, 80, 170),
    "pedestrian": (190, 90, 60),
    "cyclist": (130, 80, 150),  # purple: far from the lamp colours the light classifier reads
    "housing": (38, 38, 40),
}
SUN = np.array([0.45, 0.30, 0.84])  # direction to the sun, map frame (normalised below)
SUN = SUN / np.linalg.norm(SUN)


@dataclass(frozen=True)
class CameraConfig:
    """Sensor parameters (SI units; angles in degrees where named so)."""

    width: int = 1280
    height: int = 720
    hfov_deg: float = 60.0
    rate_hz: float = 10.0
    max_depth: float = 120.0  # m: nothing further is drawn
    near: float = 0.3  # m: near clipping plane
    encoding: str = "jpeg"
    jpeg_quality: int = 90
    quad_step: float = 2.0  # m between road-quad edges
    mount: Extrinsics = field(default_factory=lambda: Extrinsics(x=1.2, y=0.0, z=1.5))

    def validate(self) -> None:
        if not (16 <= self.width <= 3840 and 16 <= self.height <= 2160):
            raise ValueError("camera size: 16..3840 x 16..2160 pixels")
        if not 1.0 <= self.hfov_deg <= 170.0:
            raise ValueError("camera hfov_deg must be within 1..170")
        if self.rate_hz <= 0 or not 0 < self.near < self.max_depth:
            raise ValueError("camera: rate_hz > 0 and 0 < near < max_depth")
        if self.encoding not in ("jpeg", "rgb8"):
            raise ValueError("camera encoding: jpeg or rgb8")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError("camera jpeg_quality: 1..100")
        if self.quad_step <= 0:
            raise ValueError("camera quad_step must be > 0")

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


def intrinsics(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """K of the ideal pinhole with square pixels and the principal point at the image centre."""
    f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def _rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


SENSOR_TO_OPTICAL = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
"""(x, y, z)_opt = (-y, -z, x)_sensor (schemas/FRAMES.md)."""


def world_to_optical(mount: Extrinsics, pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with p_opt = R p_map + t for the body pose (x, y, yaw) on flat ground."""
    x, y, yaw = pose
    rb = _rot(0.0, 0.0, yaw)
    rs = _rot(mount.roll, mount.pitch, mount.yaw)
    origin = np.array([x, y, 0.0]) + rb @ np.array([mount.x, mount.y, mount.z])  # camera centre, map frame
    r_ms = rb @ rs  # sensor -> map
    r = SENSOR_TO_OPTICAL @ r_ms.T
    return r, -r @ origin


def project(points: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) and depths Z (N,) of map points (N, 3) (pixels meaningless where Z <= 0)."""
    p = np.asarray(points, dtype=float) @ R.T + t
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * p[:, 0] / z + K[0, 2]
        v = K[1, 1] * p[:, 1] / z + K[1, 2]
    return np.column_stack((u, v)), z


@dataclass(frozen=True)
class LightSet:
    """Traffic lights to draw: signal position (map, m), the heading of the approach they face, state."""

    x: np.ndarray
    y: np.ndarray
    approach: np.ndarray  # rad: the controlled traffic's direction of travel (the face looks against it)
    state: np.ndarray  # GREEN / YELLOW / RED / OFF

    @staticmethod
    def empty() -> LightSet:
        z = np.zeros(0)
        return LightSet(z, z, z, np.zeros(0, dtype=np.int8))


@dataclass(frozen=True)
class _RoadMesh:
    """A map's ground quads (Q, 4, 2) with a kind (0 sidewalk, 1 road) and marking segments (M, 2, 2)."""

    quads: np.ndarray
    quad_kind: np.ndarray
    quad_junction: np.ndarray  # bool: on a junction connector (overlapping quads: filled one by one)
    quad_centre: np.ndarray
    marks: np.ndarray
    mark_centre: np.ndarray


_MESHES: dict[tuple[int, float], _RoadMesh] = {}


def road_mesh(roadmap: RoadMap, step: float) -> _RoadMesh:
    """Ground quads and marking segments of every lane of `roadmap` (cached per map object and step)."""
    key = (id(roadmap), step)
    mesh = _MESHES.get(key)
    if mesh is not None:
        return mesh
    quads, kinds, juncs, marks = [], [], [], []
    for lk in sorted(roadmap.lanes, key=lambda k: (k.road, k.section, k.lane)):
        lane = roadmap.lanes[lk]
        if len(lane.x) < 2:
            continue
        if lane.type == "sidewalk":
            kind = 0
        elif lane.type in ("driving", "bidirectional", "parking", "shoulder", "entry", "exit", "onRamp", "offRamp"):
            kind = 1
        else:
            continue
        n = max(round(lane.length / step), 1)
        idx = np.unique(np.searchsorted(lane.distance, np.linspace(0.0, lane.length, n + 1)).clip(0, len(lane.x) - 1))
        if len(idx) < 2:
            continue
        lb, rb = lane.left_boundary[idx], lane.right_boundary[idx]
        q = np.stack((lb[:-1], lb[1:], rb[1:], rb[:-1]), axis=1)
        quads.append(q)
        kinds.append(np.full(len(q), kind, dtype=np.int8))
        juncs.append(np.full(len(q), lane.in_junction))
        if kind == 1 and lane.type == "driving" and not lane.in_junction:
            for border in (lb, rb):
                marks.append(np.stack((border[:-1], border[1:]), axis=1))
    if quads:
        qa = np.concatenate(quads)
        ka = np.concatenate(kinds)
        ja = np.concatenate(juncs)
    else:
        qa, ka, ja = np.zeros((0, 4, 2)), np.zeros(0, dtype=np.int8), np.zeros(0, dtype=bool)
    ma = np.concatenate(marks) if marks else np.zeros((0, 2, 2))
    mesh = _RoadMesh(qa, ka, ja, qa.mean(axis=1), ma, ma.mean(axis=1))
    _MESHES[key] = mesh
    weakref.finalize(roadmap, _MESHES.pop, key, None)
    return mesh


def _clip_near(poly: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a 3D polygon (optical frame, (N, 3)) to z >= near."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            s = (near - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


# Box faces by corner index: corners 0-3 bottom (+x+y, +x-y, -x-y, -x+y in the box frame), 4-7 top.
_FACES = np.array([[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 6, 7]])
_FACE_NORMALS_LOCAL = np.array([[1.0, 0, 0], [0, -1.0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])


_JUNCTION_POINTS: dict[int, dict[str, np.ndarray]] = {}


def _junction_points(roadmap: RoadMap) -> dict[str, np.ndarray]:
    """(N, 2) centreline points of every junction's connector lanes (cached per map object)."""
    key = id(roadmap)
    pts = _JUNCTION_POINTS.get(key)
    if pts is None:
        acc: dict[str, list[np.ndarray]] = {}
        for lane in roadmap.lanes.values():
            if lane.in_junction:
                acc.setdefault(lane.junction, []).append(np.column_stack((lane.x, lane.y)))
        pts = {j: np.concatenate(v) for j, v in acc.items()}
        _JUNCTION_POINTS[key] = pts
        weakref.finalize(roadmap, _JUNCTION_POINTS.pop, key, None)
    return pts


def signal_heads(roadmap: RoadMap, sig) -> list[tuple[float, float, float]]:
    """(x, y, approach heading) of a traffic light's heads, from the map alone (the simulator and perception agree).

    The near head stands at the OpenDRIVE signal position; a far-side head repeats it across the junction
    (the signal position moved along the approach by the junction's extent: the farthest connector point
    of the junction ahead of the stop line), so a vehicle waiting at the stop line, whose camera no longer
    sees the near head beside it, still sees the light. The approach heading is that of the first
    controlled junction connector at its start (or of the controlled lane at its end).
    """
    lanes = [roadmap.lanes[k] for k in sig.controlled_lanes if k in roadmap.lanes]
    conn = next((ln for ln in lanes if ln.in_junction), None)
    if conn is None:
        if not lanes:
            return [(float(sig.x), float(sig.y), float(sig.heading) + math.pi)]
        ln = lanes[0]
        return [(float(sig.x), float(sig.y), float(ln.heading[-1]))]
    h = float(conn.heading[0])
    c, s = math.cos(h), math.sin(h)
    pts = _junction_points(roadmap).get(conn.junction)
    heads = [(float(sig.x), float(sig.y), h)]
    if pts is not None and len(pts):
        ahead = float(((pts[:, 0] - conn.x[0]) * c + (pts[:, 1] - conn.y[0]) * s).max())
        along = (sig.x - conn.x[0]) * c + (sig.y - conn.y[0]) * s  # the signal's own offset past the stop line
        reach = float(np.clip(ahead - along, FAR_HEAD_MIN, FAR_HEAD_MAX))
        heads.append((float(sig.x) + c * reach, float(sig.y) + s * reach, h))
    return heads


FAR_HEAD_MIN, FAR_HEAD_MAX = 6.0, 45.0  # m: clamp of the far-side head's distance past the near one


class Camera:
    """The sensor: intrinsics, mount, the map's road mesh and static boxes."""

    def __init__(
        self, config: CameraConfig | None = None, roadmap: RoadMap | None = None, statics: StaticBoxes | None = None
    ) -> None:
        self.config = config or CameraConfig()
        self.config.validate()
        c = self.config
        self.K = intrinsics(c.width, c.height, c.hfov_deg)
        self.mesh = road_mesh(roadmap, c.quad_step) if roadmap is not None else None
        self.statics = statics
        self._background = self._make_background()
        self._lights_cache: tuple[int, LightSet] | None = None
        self._lights_owner = np.zeros(0, dtype=np.int64)

    # --- geometry --------------------------------------------------------------------------------

    def extrinsics_of(self, pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """(R, t): map -> optical for the ego body pose (x, y, yaw)."""
        return world_to_optical(self.config.mount, pose)

    def project(self, points: np.ndarray, pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) and depths (N,) of map points (N, 3) seen from the ego body pose."""
        r, t = self.extrinsics_of(pose)
        return project(points, self.K, r, t)

    def _make_background(self) -> np.ndarray:
        c = self.config
        img = np.empty((c.height, c.width, 3), dtype=np.uint8)
        # Horizon: the image row of a far point straight ahead at the camera's height.
        r, t = world_to_optical(c.mount, (0.0, 0.0, 0.0))
        fwd = np.array([[1e6, 0.0, c.mount.z]])
        vh = float(project(fwd, self.K, r, t)[0][0, 1])
        rows = np.arange(c.height, dtype=float)
        a = np.clip(rows / max(vh, 1.0), 0.0, 1.0)[:, None]
        sky = (SKY_TOP[None, :] * (1 - a) + SKY_HORIZON[None, :] * a).astype(np.uint8)
        img[:] = sky[:, None, :]
        h0 = int(np.clip(math.ceil(vh), 0, c.height))
        img[h0:] = GROUND
        return img

    # --- rendering --------------------------------------------------------------------------------

    def render(
        self,
        pose: tuple[float, float, float],
        actors=None,
        actor_kinds: list[str] | None = None,
        lights: LightSet | None = None,
    ) -> np.ndarray:
        """The (H, W, 3) uint8 RGB image from the ego body pose (x, y, yaw).

        `actors`: a :class:`services.simulator.sensors.lidar.Boxes` (or None), `actor_kinds` their kinds.
        """
        c = self.config
        img = self._background.copy()
        r, t = self.extrinsics_of(pose)
        cam = -r.T @ t  # camera centre in the map frame
        if self.mesh is not None:
            self._draw_ground(img, r, t, cam)
        boxes = []
        if self.statics is not None and self.statics.n:
            st = self.statics
            k = st.within(float(cam[0]), float(cam[1]), c.max_depth)
            for i in k:
                kind = "building" if st.kind[i] == BUILDING else "pole"
                boxes.append((st.x[i], st.y[i], 0.0, st.yaw[i], st.length[i], st.width[i], st.height[i], kind, None))
        if actors is not None and actors.n:
            kinds = actor_kinds or ["vehicle"] * actors.n
            near = np.hypot(actors.x - cam[0], actors.y - cam[1]) <= c.max_depth
            for i in np.flatnonzero(near):
                boxes.append(
                    (
                        actors.x[i],
                        actors.y[i],
                        0.0,
                        actors.yaw[i],
                        actors.length[i],
                        actors.width[i],
                        actors.height[i],
                        kinds[i],
                        None,
                    )
                )
        if lights is not None and len(lights.x):
            g = HOUSING
            near = np.hypot(lights.x - cam[0], lights.y - cam[1]) <= c.max_depth
            bottom = g.centre_z - 0.5 * g.height
            for i in np.flatnonzero(near):
                face = float(lights.approach[i]) + math.pi  # the housing's front looks against the traffic
                boxes.append((lights.x[i], lights.y[i], 0.0, face, g.pole_side, g.pole_side, bottom, "pole", None))
                boxes.append(
                    (
                        lights.x[i],
                        lights.y[i],
                        bottom,
                        face,
                        g.depth,
                        g.width,
                        g.height,
                        "housing",
                        int(lights.state[i]),
                    )
                )
        if boxes:
            self._draw_boxes(img, boxes, r, t, cam)
        return img

    def _draw_ground(self, img: np.ndarray, r: np.ndarray, t: np.ndarray, cam: np.ndarray) -> None:
        c, mesh = self.config, self.mesh
        assert mesh is not None
        fwd = r[2]  # optical z axis in the map frame
        for layer in (0, 1):
            sel = np.flatnonzero(
                (mesh.quad_kind == layer)
                & (np.hypot(mesh.quad_centre[:, 0] - cam[0], mesh.quad_centre[:, 1] - cam[1]) <= c.max_depth)
            )
            if len(sel) == 0:
                continue
            q = mesh.quads[sel]
            pts = np.concatenate((q, np.zeros(q.shape[:2] + (1,))), axis=2)  # (Q, 4, 3)
            depth = (pts - cam) @ fwd
            front = (depth >= c.near).all(axis=1)
            partial = ~front & (depth >= c.near).any(axis=1)
            colour = SIDEWALK if layer == 0 else ROAD
            # cv2.fillPoly fills overlapping polygons even-odd: only the non-overlapping lane quads go in one
            # call; junction connectors overlap each other and clipped quads may overlap anything.
            single = front & ~mesh.quad_junction[sel]
            one_by_one = []
            if front.any():
                uv, _ = project(pts[front].reshape(-1, 3), self.K, r, t)
                qs = np.round(uv.reshape(-1, 4, 2) * 16).astype(np.int32)
                ok = (np.abs(qs) < 16 * 32 * max(c.width, c.height)).all(axis=(1, 2))
                s_front = single[front] & ok
                if s_front.any():
                    cv2.fillPoly(img, list(qs[s_front]), colour, lineType=cv2.LINE_8, shift=4)
                one_by_one.extend(qs[~single[front] & ok])
            for k in np.flatnonzero(partial):
                clipped = _clip_near(pts[k] @ r.T + t, c.near)
                if len(clipped) >= 3:
                    uv = self.K[:2, :2] @ (clipped[:, :2] / clipped[:, 2:3]).T + self.K[:2, 2:3]
                    one_by_one.append(np.round(uv.T * 16).astype(np.int32))
            for poly in one_by_one:
                cv2.fillConvexPoly(img, poly, colour, lineType=cv2.LINE_8, shift=4)
        if len(mesh.marks):
            sel = np.flatnonzero(
                np.hypot(mesh.mark_centre[:, 0] - cam[0], mesh.mark_centre[:, 1] - cam[1]) <= 0.6 * c.max_depth
            )
            m = mesh.marks[sel]
            pts = np.concatenate((m, np.full(m.shape[:2] + (1,), 0.01)), axis=2)
            depth = (pts - cam) @ fwd
            ok = (depth >= 2.0 * c.near).all(axis=1)
            if ok.any():
                uv, _ = project(pts[ok].reshape(-1, 3), self.K, r, t)
                segs = np.round(uv.reshape(-1, 2, 2) * 16).astype(np.int32)
                inside = (np.abs(segs) < 16 * 8 * max(c.width, c.height)).all(axis=(1, 2))
                cv2.polylines(img, list(segs[inside]), False, MARKING, 2, lineType=cv2.LINE_AA, shift=4)

    def _draw_boxes(self, img, boxes, r, t, cam) -> None:
        c = self.config
        b = np.array([row[:7] for row in boxes], dtype=float)
        x, y, z0, yaw, ln, wd, ht = b.T
        kinds = [row[7] for row in boxes]
        states = [row[8] for row in boxes]
        # Corners (B, 8, 3) in the map frame.
        kx = np.array([1.0, 1.0, -1.0, -1.0])
        ky = np.array([1.0, -1.0, -1.0, 1.0])
        cy_, sy_ = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        lx, ly = kx[None, :] * 0.5 * ln[:, None], ky[None, :] * 0.5 * wd[:, None]
        px = x[:, None] + cy_ * lx - sy_ * ly
        py = y[:, None] + sy_ * lx + cy_ * ly
        corners = np.empty((len(b), 8, 3))
        corners[:, :4, 0], corners[:, 4:, 0] = px, px
        corners[:, :4, 1], corners[:, 4:, 1] = py, py
        corners[:, :4, 2] = z0[:, None]
        corners[:, 4:, 2] = (z0 + ht)[:, None]
        opt = corners @ r.T + t  # (B, 8, 3) optical
        zs = opt[..., 2]
        keep = (zs >= c.near).any(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.K[0, 0] * opt[..., 0] / zs + self.K[0, 2]
            v = self.K[1, 1] * opt[..., 1] / zs + self.K[1, 2]
        allfront = (zs >= c.near).all(axis=1)
        offscreen = allfront & (
            (u.max(axis=1) < 0) | (u.min(axis=1) > c.width) | (v.max(axis=1) < 0) | (v.min(axis=1) > c.height)
        )
        keep &= ~offscreen
        # Face normals (B, 5, 3) in the map frame and their shading.
        nl = _FACE_NORMALS_LOCAL
        nx = cy_ * nl[None, :, 0] - sy_ * nl[None, :, 1]
        ny = sy_ * nl[None, :, 0] + cy_ * nl[None, :, 1]
        nz = np.broadcast_to(nl[None, :, 2], nx.shape)
        normals = np.stack((nx, ny, nz), axis=2)
        face_centre = corners[:, _FACES].mean(axis=2)  # (B, 5, 3)
        facing = ((cam[None, None, :] - face_centre) * normals).sum(axis=2) > 1e-9
        shade = 0.55 + 0.45 * np.clip(normals @ SUN, 0.0, 1.0)
        dist = np.hypot(x - cam[0], y - cam[1])
        order = np.argsort(-dist, kind="stable")
        uv16 = np.round(np.stack((u, v), axis=2) * 16)
        for i in order:
            if not keep[i]:
                continue
            base = np.array(COLOURS[kinds[i]], dtype=float)
            for f in np.flatnonzero(facing[i]):
                idx = _FACES[f]
                colour = tuple(int(v_) for v_ in np.clip(base * shade[i, f], 0, 255))
                if allfront[i]:
                    poly = uv16[i, idx].astype(np.int32)
                else:
                    clipped = _clip_near(opt[i, idx], c.near)
                    if len(clipped) < 3:
                        continue
                    uvc = self.K[:2, :2] @ (clipped[:, :2] / clipped[:, 2:3]).T + self.K[:2, 2:3]
                    poly = np.round(uvc.T * 16).astype(np.int32)
                if np.abs(poly).max() > 16 * 32 * max(c.width, c.height):
                    continue
                cv2.fillConvexPoly(img, poly, colour, lineType=cv2.LINE_8, shift=4)
            if states[i] is not None and facing[i, 0] and allfront[i]:
                self._draw_lamps(img, corners[i], yaw[i], z0[i], states[i], r, t)

    def _draw_lamps(self, img, corners, yaw, z0, state, r, t) -> None:
        """The three lamps on the housing's front face (+x of the box frame)."""
        g = HOUSING
        centre = corners[:4].mean(axis=0)
        fx, fy = math.cos(yaw), math.sin(yaw)
        zc = z0 + 0.5 * g.height
        lamp_pts = np.array(
            [
                [centre[0] + fx * (0.5 * g.depth + 0.01), centre[1] + fy * (0.5 * g.depth + 0.01), zc + dz]
                for dz in (g.lamp_spacing, 0.0, -g.lamp_spacing)
            ]
        )
        uv, z = project(lamp_pts, self.K, r, t)
        for k, lamp in enumerate(LAMP_ORDER):
            if z[k] <= self.config.near:
                continue
            rad = max(self.K[0, 0] * g.lamp_radius / z[k], 0.6)
            colour = LIT[lamp] if state == lamp else DARK[lamp]
            cv2.circle(
                img,
                (round(uv[k, 0] * 16), round(uv[k, 1] * 16)),
                round(rad * 16),
                colour,
                -1,
                lineType=cv2.LINE_AA,
                shift=4,
            )

    # --- the World --------------------------------------------------------------------------------

    def lights_of(self, world) -> LightSet:
        """The World's traffic-light heads (:func:`signal_heads`, cached) with this tick's states."""
        lc = world.lights
        if self._lights_cache is None or self._lights_cache[0] != id(lc):
            xs, ys, hs, owner = [], [], [], []
            for li, sig in enumerate(lc.signals):
                for x, y, h in signal_heads(world.roadmap, sig):
                    xs.append(x)
                    ys.append(y)
                    hs.append(h)
                    owner.append(li)
            self._lights_owner = np.array(owner, dtype=np.int64)
            self._lights_cache = (
                id(lc),
                LightSet(np.array(xs), np.array(ys), np.array(hs), np.zeros(len(xs), np.int8)),
            )
        ls = self._lights_cache[1]
        state = np.asarray(lc.state)
        return LightSet(ls.x, ls.y, ls.approach, state[self._lights_owner] if len(state) else ls.state)

    @property
    def lights_owner(self) -> np.ndarray:
        """Per head of the last :meth:`lights_of`: the index of its light in the World's LightController."""
        return self._lights_owner

    def camera_centre(self, pose: tuple[float, float, float]) -> tuple[float, float]:
        """Map (x, y) of the camera's optical centre for the ego body pose."""
        r, t = self.extrinsics_of(pose)
        c = -r.T @ t
        return float(c[0]), float(c[1])

    def render_world(self, world, pose: tuple[float, float, float] | None = None) -> np.ndarray:
        """A frame of a :class:`~services.simulator.world.World` at its current tick (ego excluded)."""
        from services.simulator.sensors.lidar import actor_boxes

        boxes, _, kinds = actor_boxes(world)
        if pose is None:
            x, y = world.ego.centre
            pose = (x, y, world.ego.state.yaw)
        return self.render(pose, boxes, kinds, self.lights_of(world))

    def image_message(
        self,
        image: np.ndarray,
        *,
        session: str,
        tick: int,
        stamp: float,
        sensor: str = "camera_front",
        encoding: str | None = None,
    ) -> CameraImage:
        """The wire CameraImage of a rendered frame."""
        c = self.config
        enc = encoding or c.encoding
        return CameraImage(
            session=session,
            tick=tick,
            stamp=stamp,
            sensor=sensor,
            extrinsics=c.mount,
            width=c.width,
            height=c.height,
            K=[float(v) for v in self.K.ravel()],
            encoding=enc,  # type: ignore[arg-type]
            data=encode_image(image, enc, c.jpeg_quality),
        )


def camera_for(world, config: CameraConfig | None = None) -> Camera:
    """A Camera over a World's map and roadside statics."""
    from services.simulator.world.buildings import statics_for

    return Camera(config, world.roadmap, statics_for(world.roadmap))


def bench(argv: list[str] | None = None) -> int:
    """`paas bench camera [--json]`: render and JPEG-encode times per frame over scenario drives."""
    import argparse
    import json
    import time

    p = argparse.ArgumentParser(prog="paas bench camera", description=bench.__doc__)
    p.add_argument("--json", action="store_true")
    p.add_argument("--scenarios", nargs="*", default=["red_light_queue", "junction_pedestrians", "long_route_mixed"])
    p.add_argument("--frames", type=int, default=60, help="frames per scenario (one every 0.5 s of driving)")
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--height", type=int, default=720)
    a = p.parse_args(argv)
    from services.perception.drive import drive

    cfg = CameraConfig(width=a.width, height=a.height)
    render, enc, sizes = [], [], []
    for name in a.scenarios:
        cam = None
        for k, run in enumerate(drive(name, None, a.frames * 0.5, rate_hz=2.0)):
            if cam is None:
                cam = camera_for(run.world, cfg)
                cam.render_world(run.world)  # warm-up
            t0 = time.perf_counter()
            img = cam.render_world(run.world)
            t1 = time.perf_counter()
            msg = cam.image_message(img, session="bench", tick=k, stamp=0.0)
            t2 = time.perf_counter()
            render.append(t1 - t0)
            enc.append(t2 - t1)
            sizes.append(len(msg.data))
    r, e = np.array(render) * 1e3, np.array(enc) * 1e3
    res = {
        "frames": len(render),
        "resolution": f"{a.width}x{a.height}",
        "render_ms": {"median": float(np.median(r)), "p95": float(np.percentile(r, 95)), "max": float(r.max())},
        "jpeg_ms": {"median": float(np.median(e)), "p95": float(np.percentile(e, 95)), "max": float(e.max())},
        "jpeg_kb_median": float(np.median(sizes) / 1024),
    }
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"{res['frames']} frames at {res['resolution']}")
        for key in ("render_ms", "jpeg_ms"):
            s = res[key]
            print(f"  {key:>10}: median {s['median']:.2f}  p95 {s['p95']:.2f}  max {s['max']:.2f}")
        print(f"  JPEG size median {res['jpeg_kb_median']:.0f} KiB")
    return 0
