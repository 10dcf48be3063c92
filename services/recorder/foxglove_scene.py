"""Scene items (services/recorder/scene.py) -> Foxglove's own messages, on foxglove-sdk channels.

The one conversion shared by `paas export foxglove` (an MCAP sink) and the live `paas foxglove`
bridge (a WebSocket sink): both log into a `foxglove.Context` through `FoxgloveScene`, which owns
one channel per scene layer, all in the `map` frame:

  /map /route /actors /traffic_lights /predictions /reference_path /planner/candidates
  /planner/trajectory   foxglove.SceneUpdate (one entity per layer, replaced on every update)
  /tf                   foxglove.FrameTransforms (map -> ego, per GroundTruth; follow `ego` in the 3-D panel)
  /lidar                foxglove.PointCloud (float32 x, y, z, intensity, map frame), when the session has LiDAR

Lines are LinePrimitives (line strips with per-point speed colours, or line lists for dashed and
many-segment lines), actors CubePrimitives, traffic lights CylinderPrimitives; sizes in metres.
"""

from __future__ import annotations

import math

import numpy as np
from foxglove import Context
from foxglove.channels import FrameTransformsChannel, PointCloudChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    PointCloud,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector3,
)

from services.recorder.scene import Box, Cloud, Disc, EgoPose, Item, Layer, Polyline

MAP_FRAME = "map"
EGO_FRAME = "ego"
TF_TOPIC = "/tf"
TOPICS = {
    "map": "/map",
    "route": "/route",
    "actors": "/actors",
    "traffic_lights": "/traffic_lights",
    "predictions": "/predictions",
    "reference_path": "/reference_path",
    "candidates": "/planner/candidates",
    "trajectory": "/planner/trajectory",
    "tracks": "/perception/tracks",
}
"""Scene layer -> Foxglove topic."""


def timestamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _color(c) -> Color:
    return Color(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))


def _yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=float(x), y=float(y), z=float(z)), orientation=_yaw_quaternion(float(yaw)))


def line_primitive(line: Polyline, z: float) -> LinePrimitive:
    pts = np.asarray(line.points, dtype=float)
    points = [Point3(x=x, y=y, z=z) for x, y in pts.tolist()]
    kind = LinePrimitiveLineType.LineList if line.segments else LinePrimitiveLineType.LineStrip
    if line.colors is not None:
        colors = [Color(r=r, g=g, b=b, a=a) for r, g, b, a in np.asarray(line.colors, dtype=float).tolist()]
        return LinePrimitive(type=kind, thickness=line.width, points=points, colors=colors)
    return LinePrimitive(type=kind, thickness=line.width, points=points, color=_color(line.color))


def cube(box: Box) -> CubePrimitive:
    return CubePrimitive(
        pose=_pose(box.x, box.y, box.height / 2.0, box.yaw),
        size=Vector3(x=box.length, y=box.width, z=box.height),
        color=_color(box.color),
    )


def cylinder(disc: Disc) -> CylinderPrimitive:
    d = 2.0 * disc.radius
    return CylinderPrimitive(pose=_pose(disc.x, disc.y, 3.0), size=Vector3(x=d, y=d, z=0.8), color=_color(disc.color))


_LAYER_Z = {"map": 0.0, "route": 0.01, "reference_path": 0.05, "candidates": 0.1, "predictions": 0.12}


def scene_update(layer: Layer) -> SceneUpdate:
    """One entity holding the whole layer (it replaces the layer's previous entity)."""
    z = _LAYER_Z.get(layer.name, 0.15)
    entity = SceneEntity(
        timestamp=timestamp(layer.stamp_ns),
        frame_id=MAP_FRAME,
        id=layer.name,
        lines=[line_primitive(line, z) for line in layer.lines if len(line.points) >= 2],
        cubes=[cube(b) for b in layer.boxes],
        cylinders=[cylinder(d) for d in layer.discs],
    )
    return SceneUpdate(entities=[entity])


def frame_transforms(pose: EgoPose) -> FrameTransforms:
    tf = FrameTransform(
        timestamp=timestamp(pose.stamp_ns),
        parent_frame_id=MAP_FRAME,
        child_frame_id=EGO_FRAME,
        translation=Vector3(x=pose.x, y=pose.y, z=0.0),
        rotation=_yaw_quaternion(pose.yaw),
    )
    return FrameTransforms(transforms=[tf])


_FLOAT32 = PackedElementFieldNumericType.Float32


def point_cloud(cloud: Cloud) -> PointCloud:
    xyz = np.asarray(cloud.xyz, dtype=float).reshape(-1, 3)
    intensity = np.zeros(len(xyz)) if cloud.intensity is None else np.asarray(cloud.intensity, dtype=float)
    packed = np.ascontiguousarray(np.column_stack([xyz, intensity]), dtype="<f4")
    names = ("x", "y", "z", "intensity")
    fields = [PackedElementField(name=n, offset=4 * i, type=_FLOAT32) for i, n in enumerate(names)]
    return PointCloud(
        timestamp=timestamp(cloud.stamp_ns),
        frame_id=MAP_FRAME,
        pose=_pose(0.0, 0.0, 0.0),
        point_stride=16,
        fields=fields,
        data=packed.tobytes(),
    )


class FoxgloveScene:
    """Logs scene items on Foxglove channels of `context` (one per layer, created on first use)."""

    def __init__(self, context: Context) -> None:
        self.context = context
        self.counts: dict[str, int] = {}
        self._scene: dict[str, SceneUpdateChannel] = {}
        self._clouds: dict[str, PointCloudChannel] = {}
        self._tf: FrameTransformsChannel | None = None

    def _count(self, topic: str) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def log(self, item: Item) -> None:
        """Convert and log one scene item at its own stamp (log time)."""
        if isinstance(item, Layer):
            topic = TOPICS.get(item.name, f"/{item.name}")
            channel = self._scene.get(topic)
            if channel is None:
                channel = self._scene[topic] = SceneUpdateChannel(topic, context=self.context)
            channel.log(scene_update(item), log_time=item.stamp_ns)
        elif isinstance(item, EgoPose):
            if self._tf is None:
                self._tf = FrameTransformsChannel(TF_TOPIC, context=self.context)
            topic = TF_TOPIC
            self._tf.log(frame_transforms(item), log_time=item.stamp_ns)
        else:
            topic = f"/{item.name}"
            pc = self._clouds.get(topic)
            if pc is None:
                pc = self._clouds[topic] = PointCloudChannel(topic, context=self.context)
            pc.log(point_cloud(item), log_time=item.stamp_ns)
        self._count(topic)

    def log_all(self, items: list[Item]) -> None:
        for item in items:
            self.log(item)

    def close(self) -> None:
        for channel in (*self._scene.values(), *self._clouds.values(), *([self._tf] if self._tf else [])):
            channel.close()
