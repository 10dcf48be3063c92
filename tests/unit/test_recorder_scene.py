"""The scene conversion shared by the Foxglove export, the live bridge and the renderer."""

from __future__ import annotations

import math

import msgspec
import numpy as np

from paas import bus
from schemas import keys
from schemas.perception import Extrinsics, LidarSweep, TrackedObjects, encode_points
from schemas.planner import (
    CandidateInfo,
    EgoState,
    Obstacle,
    PlanReply,
    PlanRequest,
    Polyline,
    Prediction,
    RoadBounds,
    Trajectory,
)
from schemas.session import Actor, EgoTruth, GroundTruth, MapReply, ObjectPrediction, PredictionSet, TrafficLight
from services.recorder import foxglove_scene as fs
from services.recorder.core import message_type_of
from services.recorder.scene import (
    BLUE,
    EGO_COLOR,
    LIGHT_COLORS,
    ORANGE,
    RED,
    Cloud,
    EgoPose,
    Layer,
    SessionScene,
    dashes,
    layers_named,
    map_layer,
    polyline_segments,
    speed_colors,
)
from tests.support.protobuf import fields as pb_fields

SID = "scene-test"


def _gt(tick: int = 0) -> GroundTruth:
    return GroundTruth(
        session=SID,
        tick=tick,
        stamp=tick * 0.05,
        ego=EgoTruth(x=1.0, y=2.0, yaw=0.3, v=4.0),
        actors=[
            Actor(id="car", kind="vehicle", x=20.0, y=2.0, yaw=0.0, v=3.0),
            Actor(id="ped", kind="pedestrian", x=10.0, y=6.0, yaw=1.0, length=0.5, width=0.5),
        ],
        traffic_lights=[
            TrafficLight(id="7", state="red", x=30.0, y=5.0, stop_x=[28.0, 28.0], stop_y=[0.0, 3.5]),
        ],
    )


def _request(rid: str = "r1") -> PlanRequest:
    hyp = Prediction(probability=0.8, dt=0.1, x=[20.0, 21.0, 22.0], y=[2.0, 2.0, 2.0], yaw=[0.0, 0.0, 0.0])
    return PlanRequest(
        request_id=rid,
        stamp=0.0,
        ego=EgoState(x=1.0, y=2.0, yaw=0.0, v=4.0),
        reference_path=Polyline(x=[0.0, 50.0], y=[2.0, 2.0]),
        road=RoadBounds(left=2.0, right=-2.0),
        desired_speed=8.0,
        obstacles=[Obstacle(id="car", kind="vehicle", x=20.0, y=2.0, yaw=0.0, predictions=[hyp])],
    )


def _reply(rid: str = "r1") -> PlanReply:
    t = Trajectory(
        t=[0.0, 0.1, 0.2], x=[1.0, 2.0, 3.0], y=[2.0, 2.0, 2.0], yaw=[0.0] * 3, v=[0.2, 3.0, 9.0], a=[0.0] * 3,
        kappa=[0.0] * 3,
    )  # fmt: skip
    candidates = [
        CandidateInfo(mode="stopping", T=4.0, d=0.0, x=[1.0, 2.0], y=[2.0, 2.0], v=[0.1, 0.2], cost=1.0, feasible=True),
        CandidateInfo(
            mode="stopping", T=4.0, d=1.0, x=[1.0, 2.0], y=[3.0, 3.0], v=[1.0, 1.0], cost=2.0, feasible=False
        ),
    ]
    return PlanReply(request_id=rid, mode="velocity_keeping", trajectory=t, candidates=candidates)


def test_speed_colours_follow_the_papers_three_bands() -> None:
    got = speed_colors(np.array([0.0, 0.49, 0.5, 4.99, 5.0, 20.0]))
    assert [tuple(c) for c in got] == [BLUE, BLUE, ORANGE, ORANGE, RED, RED]


def test_dashes_cut_a_line_into_on_off_segments() -> None:
    segs = dashes(np.array([[0.0, 0.0], [10.0, 0.0]]), on=1.0, off=1.0).reshape(-1, 2, 2)
    assert len(segs) == 5
    np.testing.assert_allclose(segs[:, 0, 0], [0.0, 2.0, 4.0, 6.0, 8.0])
    np.testing.assert_allclose(segs[:, 1, 0] - segs[:, 0, 0], 1.0)
    assert dashes(np.zeros((1, 2))).shape == (0, 2)


def test_polyline_segments_join_consecutive_points() -> None:
    p = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    np.testing.assert_array_equal(polyline_segments(p), [[0, 0], [1, 0], [1, 0], [1, 1]])


def test_ground_truth_gives_ego_pose_boxes_and_lights() -> None:
    scene = SessionScene()
    items = scene.feed(keys.session_ground_truth(SID), bus.encode(_gt(3)), 123)
    pose = next(i for i in items if isinstance(i, EgoPose))
    assert (pose.x, pose.y, pose.yaw, pose.sim_stamp, pose.stamp_ns) == (1.0, 2.0, 0.3, 3 * 0.05, 123)
    (actors,) = layers_named(items, "actors")
    assert [b.id for b in actors.boxes] == ["ego", "car", "ped"]
    assert actors.boxes[0].color == EGO_COLOR and actors.boxes[2].length == 0.5
    (lights,) = layers_named(items, "traffic_lights")
    assert lights.discs[0].color == LIGHT_COLORS["red"]
    np.testing.assert_array_equal(lights.lines[0].points, [[28.0, 0.0], [28.0, 3.5]])


def test_plan_messages_give_reference_predictions_candidates_and_trajectory() -> None:
    scene = SessionScene()
    items = scene.feed(keys.session_planner_request(SID), bus.encode(_request()), 1)
    (ref,) = layers_named(items, "reference_path")
    assert ref.lines[0].segments and len(ref.lines[0].points) > 10  # dotted: many short dashes
    (pred,) = layers_named(items, "predictions")
    np.testing.assert_array_equal(pred.lines[0].points[:, 0], [20.0, 21.0, 22.0])
    items = scene.feed(keys.session_planner_reply(SID), bus.encode(_reply()), 2)
    (cands,) = layers_named(items, "candidates")
    assert len(cands.lines) == 1  # the rejected candidate is left out by default
    assert [tuple(c) for c in cands.lines[0].colors] == [BLUE, BLUE]
    (traj,) = layers_named(items, "trajectory")
    assert [tuple(c) for c in traj.lines[0].colors] == [BLUE, ORANGE, RED]
    with_rejected = SessionScene(rejected=True).feed(keys.session_planner_reply(SID), bus.encode(_reply()), 2)
    assert len(layers_named(with_rejected, "candidates")[0].lines) == 2


def test_prediction_set_replaces_the_requests_hypotheses() -> None:
    scene = SessionScene()
    hyp = Prediction(probability=1.0, dt=0.1, x=[5.0, 6.0], y=[0.0, 0.0], yaw=[0.0, 0.0])
    ps = PredictionSet(
        session=SID, tick=0, stamp=0.0, objects=[ObjectPrediction(id="a", kind="vehicle", predictions=[hyp])]
    )
    (pred,) = layers_named(scene.feed(keys.session_predictions(SID), bus.encode(ps), 1), "predictions")
    assert pred.lines[0].id == "a/0"
    assert not layers_named(scene.feed(keys.session_planner_request(SID), bus.encode(_request()), 2), "predictions")


def test_candidates_come_from_the_source_when_replies_lack_them() -> None:
    asked = []

    def source(req: PlanRequest) -> list[CandidateInfo]:
        asked.append(req.request_id)
        return _reply().candidates or []

    scene = SessionScene(candidates=source, lazy=True)
    scene.feed(keys.session_planner_request(SID), bus.encode(_request("r9")), 1)
    bare = _reply("r9")
    bare.candidates = None
    items = scene.feed(keys.session_planner_reply(SID), bus.encode(bare), 2)
    assert not layers_named(items, "candidates") and asked == []  # lazy: nothing computed yet
    layer = scene.candidates_now()
    assert asked == ["r9"] and layer is not None and len(layer.lines) == 1
    assert scene.candidates_now() is layer and asked == ["r9"]  # computed once


def test_undecodable_and_unknown_messages_draw_nothing() -> None:
    scene = SessionScene()
    assert scene.feed(keys.session_ground_truth(SID), b"\xc1garbage", 1) == []
    assert scene.decode_errors == 1
    assert scene.feed(keys.session(SID, "something", "else"), bus.encode({"a": 1}), 1) == []


def test_map_layer_of_a_town(town_path) -> None:
    layer = map_layer(town_path("Town02").read_text())
    borders, centres = layer.lines
    assert borders.segments and len(borders.points) > 1000 and len(borders.points) % 2 == 0
    assert centres.segments and len(centres.points) > 100
    # every border point lies within the map's extent (no NaN, no origin-stuck samples)
    assert np.isfinite(borders.points).all() and np.ptp(borders.points[:, 0]) > 100


def test_foxglove_scene_update_holds_the_layers_primitives() -> None:
    items = SessionScene().feed(keys.session_ground_truth(SID), bus.encode(_gt()), 5_000_000_123)
    (actors,) = layers_named(items, "actors")
    data = fs.scene_update(actors).encode()
    entity = pb_fields(pb_fields(data)[2][0])
    assert entity[3] == [b"actors"] and entity[2] == [fs.MAP_FRAME.encode()]
    assert len(entity[8]) == 3  # SceneEntity.cubes: ego + two actors
    stamp = pb_fields(entity[1][0])
    assert stamp == {1: [5], 2: [123]}
    (lights,) = layers_named(items, "traffic_lights")
    entity = pb_fields(pb_fields(fs.scene_update(lights).encode())[2][0])
    assert len(entity[10]) == 1 and len(entity[11]) == 1  # one cylinder, one stop line
    assert fs.scene_update(Layer("x", 0)).encode()  # an empty layer still clears the entity


def test_lidar_sweep_becomes_map_frame_points() -> None:
    """Sensor (1, 0, 0) on a mast 1.9 m up, ego at (10, 5) heading north: the point is 1 m north of the ego."""
    scene = SessionScene()
    gt = _gt(7)
    gt.ego = EgoTruth(x=10.0, y=5.0, yaw=math.pi / 2, v=0.0)
    scene.feed(keys.session_ground_truth(SID), bus.encode(gt), 1)
    pts = np.array([[1.0, 0.0, 0.0, 0.5], [0.0, 2.0, -1.9, 0.1]])
    sweep = LidarSweep(
        session=SID, tick=7, stamp_start=0.25, stamp_end=0.35, extrinsics=Extrinsics(z=1.9),
        count=2, points=encode_points(pts),
    )  # fmt: skip
    assert message_type_of(keys.session_lidar(SID)) == ("session_lidar", LidarSweep)
    (cloud,) = scene.feed(keys.session_lidar(SID), bus.encode(sweep), 2)
    assert isinstance(cloud, Cloud) and cloud.name == "lidar"
    np.testing.assert_allclose(cloud.xyz, [[10.0, 6.0, 1.9], [8.0, 5.0, 0.0]], atol=1e-6)
    np.testing.assert_allclose(cloud.intensity, [0.5, 0.1], atol=1e-6)
    pc = pb_fields(fs.point_cloud(cloud).encode())
    assert pc[4] == [(16).to_bytes(4, "little")]  # PointCloud.point_stride (fixed32)
    assert len(pc[6][0]) == 2 * 16  # PointCloud.data: x, y, z, intensity as float32
    bad = msgspec.structs.replace(sweep, count=3)
    assert scene.feed(keys.session_lidar(SID), bus.encode(bad), 3) == [] and scene.decode_errors == 1


def test_recorded_channels_have_their_message_types() -> None:
    assert message_type_of(keys.session_map(SID)) == ("session_map_reply", MapReply)
    assert message_type_of(keys.session_predictions(SID)) == ("session_predictions", PredictionSet)
    assert message_type_of(keys.session_tracks(SID))[1] is TrackedObjects
