"""The perceived frame: tracks and light observations turned into the actors and lights the agent plans on."""

from __future__ import annotations

import math
import threading
import time

import pytest

from schemas.camera import LightObservations, TrafficLightObservation
from schemas.perception import TrackedObject, TrackedObjects
from schemas.session import Actor, EgoTruth, GroundTruth, TrafficLight
from services.perception.world_view import (
    PerceptionFeed,
    actors_from_tracks,
    lights_from_observations,
    perceived_frame,
)


def _track(tid: str, kind: str = "vehicle", **kw) -> TrackedObject:
    base = {"x": 10.0, "y": 5.0, "yaw": 0.0, "v": 10.0, "a": 0.0, "length": 4.5, "width": 1.8, "height": 1.5}
    base.update(kw)
    return TrackedObject(id=tid, kind=kind, **base)


def _tracks(stamp: float, *objects: TrackedObject, status: str = "ok") -> TrackedObjects:
    return TrackedObjects(session="s", tick=round(stamp / 0.05), stamp=stamp, objects=list(objects), status=status)


def _frame(stamp: float) -> GroundTruth:
    truth = [Actor(id="npc-1", kind="vehicle", x=1.0, y=2.0, yaw=0.0, v=3.0)]
    light = TrafficLight(id="99", state="green", x=0.0, y=0.0)
    return GroundTruth(
        session="s",
        tick=round(stamp / 0.05),
        stamp=stamp,
        ego=EgoTruth(x=0.0, y=0.0, yaw=0.0, v=5.0),
        actors=truth,
        traffic_lights=[light],
    )


def _lights(stamp: float, state: str = "red") -> LightObservations:
    ob = TrafficLightObservation(
        signal="360",
        junction="26",
        lane="41:0:1",
        state=state,
        confidence=0.99,
        stop_x=30.0,
        stop_y=0.0,
        stop_map_x=130.0,
        stop_map_y=-2.0,
        distance=30.5,
    )
    return LightObservations(session="s", tick=0, stamp=stamp, state=state, observations=[ob])


def test_tracks_move_to_the_frame_stamp_at_constant_acceleration():
    t = _track("trk-1", x=0.0, y=0.0, yaw=math.pi / 2, v=10.0, a=2.0)
    (a,) = actors_from_tracks(_tracks(1.0, t), stamp=1.1)
    # s = v dt + a dt^2 / 2 along the heading (here +y)
    assert a.y == pytest.approx(10.0 * 0.1 + 0.5 * 2.0 * 0.01)
    assert a.x == pytest.approx(0.0, abs=1e-9)
    assert a.v == pytest.approx(10.2)
    assert (a.id, a.kind, a.length, a.width) == ("trk-1", "vehicle", 4.5, 1.8)


def test_braking_track_stops_instead_of_reversing():
    t = _track("trk-2", x=0.0, y=0.0, v=1.0, a=-5.0)
    (a,) = actors_from_tracks(_tracks(0.0, t), stamp=1.0)
    assert a.v == 0.0 and a.a == 0.0
    assert a.x == pytest.approx(1.0 * 0.2 - 0.5 * 5.0 * 0.04)  # stopped after 0.2 s


def test_unknown_objects_become_static_when_still_else_vehicles():
    still, moving = _track("u1", "unknown", v=0.1), _track("u2", "unknown", v=3.0)
    kinds = {a.id: a.kind for a in actors_from_tracks(_tracks(0.0, still, moving), stamp=0.0)}
    assert kinds == {"u1": "static", "u2": "vehicle"}


def test_observed_light_becomes_a_traffic_light_on_its_lane_and_unknown_means_stop_if_able():
    (light,) = lights_from_observations(_lights(0.0, "red"))
    assert (light.id, light.state, light.lanes) == ("360", "red", ["41:0:1"])
    assert (light.stop_x, light.stop_y) == ([130.0], [-2.0])
    (unknown,) = lights_from_observations(_lights(0.0, "unknown"))
    assert unknown.state == "yellow"


def test_perceived_frame_keeps_clock_and_ego_and_drops_every_true_actor_and_light():
    frame = _frame(2.0)
    seen = perceived_frame(frame, _tracks(1.95, _track("trk-7")), _lights(1.95))
    assert (seen.tick, seen.stamp, seen.ego) == (frame.tick, frame.stamp, frame.ego)
    assert [a.id for a in seen.actors] == ["trk-7"]
    assert [light.id for light in seen.traffic_lights] == ["360"]
    blind = perceived_frame(frame, None, None)
    assert blind.actors == [] and blind.traffic_lights == []


def test_feed_refuses_missing_and_stale_outputs():
    feed = PerceptionFeed(max_age_s=0.5)
    assert feed.frame(_frame(1.0)) == "perception: no tracked objects yet"
    feed.on_tracks(_tracks(1.0, _track("trk-1")))
    assert "light observations" in feed.frame(_frame(1.0))
    feed.on_lights(_lights(1.0))
    assert isinstance(feed.frame(_frame(1.2)), GroundTruth)
    assert feed.frame(_frame(1.6)) == "perception: tracks 0.60 s old"
    no_lights = PerceptionFeed(max_age_s=0.5, lights=False)
    no_lights.on_tracks(_tracks(1.0))
    assert isinstance(no_lights.frame(_frame(1.0)), GroundTruth)


def test_feed_ignores_older_and_error_messages():
    feed = PerceptionFeed(max_age_s=1.0, lights=False)
    feed.on_tracks(_tracks(1.0, _track("new")))
    feed.on_tracks(_tracks(0.9, _track("old")))
    feed.on_tracks(_tracks(1.1, status="error"))
    assert [a.id for a in feed.frame(_frame(1.0)).actors] == ["new"]
    assert feed.counts["errors"] == 1


def test_feed_waits_for_the_outputs_of_a_due_sweep_in_lockstep():
    feed = PerceptionFeed(max_age_s=1.0, lights=False)
    feed.on_tracks(_tracks(0.9, _track("a")))
    feed.on_tracks(_tracks(1.0, _track("b")))  # learns the 0.1 s period
    # not due at 1.05: answers at once with the 1.0 tracks
    t0 = time.monotonic()
    assert [a.id for a in feed.frame(_frame(1.05), wait_s=2.0).actors] == ["b"]
    assert time.monotonic() - t0 < 0.5
    # due at 1.1: the frame waits until the 1.1 tracks arrive
    threading.Timer(0.2, feed.on_tracks, args=(_tracks(1.1, _track("c")),)).start()
    t0 = time.monotonic()
    assert [a.id for a in feed.frame(_frame(1.1), wait_s=5.0).actors] == ["c"]
    assert 0.15 < time.monotonic() - t0 < 4.0
    # nothing comes: the wait ends after wait_s and the newest tracks are used (counted)
    assert [a.id for a in feed.frame(_frame(1.2), wait_s=0.2).actors] == ["c"]
    assert feed.counts["waited_out"] == 1


def test_a_slow_tracked_vehicle_stands_but_a_slow_pedestrian_still_walks():
    car = _track("trk-c", x=0.0, y=0.0, v=0.25, a=0.3)  # a parked car's filtered speed jitters like this
    walker = _track("trk-p", "pedestrian", x=0.0, y=0.0, v=0.25, length=0.6, width=0.6)
    actors = {a.id: a for a in actors_from_tracks(_tracks(0.0, car, walker), stamp=0.1)}
    assert (actors["trk-c"].v, actors["trk-c"].a, actors["trk-c"].x) == (0.0, 0.0, 0.0)
    assert actors["trk-p"].v == pytest.approx(0.25) and actors["trk-p"].x == pytest.approx(0.025)
