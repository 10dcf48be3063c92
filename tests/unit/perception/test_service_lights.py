"""The perception service's camera half without the bus: pose-source rule, light worker, config switches."""

from __future__ import annotations

import math
import threading
import time

import msgspec
import numpy as np
import pytest

from paas.config import ConfigError, load_config
from schemas.session import Route
from services.perception.config import SERVICE, PerceptionConfig
from services.perception.lights.model import WeightsError
from services.perception.poses import EgoPoses
from services.perception.service import LightWorker, latency_stats
from services.simulator.sensors.camera import camera_for

_SIM = {0: "green", 1: "yellow", 2: "red", 3: "off"}


@pytest.fixture(scope="module")
def world():
    from services.simulator.world.scenario import SCENARIO_DIR, load_scenario
    from services.simulator.world.world import World

    return World(load_scenario(f"{SCENARIO_DIR}/red_light_queue.yaml"))


@pytest.fixture(scope="module")
def camera(world):
    return camera_for(world)


@pytest.fixture
def lights(world):
    w = LightWorker(PerceptionConfig(session="s1", pose_wait_s=0.05))
    w.start(world.roadmap, world.route_message("s1"))
    return w


def _before_stop(gate, d):
    e = gate.entries[0]
    k = int(np.searchsorted(gate.s, e.s - d))
    return float(gate.x[k]), float(gate.y[k]), float(gate.heading[k])


def _image(camera, world, pose, tick=1, stamp=0.05):
    return camera.image_message(camera.render_world(world, pose), session="s1", tick=tick, stamp=stamp)


# ----------------------------------------------------------------------------- pose source


def test_auto_uses_ground_truth_until_estimates_arrive_then_only_the_estimate():
    p = EgoPoses("auto")
    p.add_truth(0.0, 1.0, 2.0, 0.0)
    p.add_truth(0.1, 2.0, 2.0, 0.0)
    assert p.at(0.05) == ((1.5, 2.0, 0.0), "ground_truth")
    assert p.add_estimate(0.0, 9.0, 9.0, 0.0, ok=False) is True  # an initialising estimate switches already
    assert p.at(0.05) == (None, "localization")  # no ok estimate yet: no pose, not ground truth
    p.add_estimate(0.0, 10.0, 0.0, 0.0)
    p.add_estimate(0.1, 12.0, 0.0, 0.2)
    (x, y, yaw), src = p.at(0.05)
    assert src == "localization" and (x, y, yaw) == pytest.approx((11.0, 0.0, 0.1))
    assert p.add_estimate(0.2, 0, 0, 0) is False  # switches once


def test_fixed_sources_never_switch_and_liveliness_switches_auto():
    gt = EgoPoses("ground_truth")
    gt.add_truth(0.0, 1.0, 0.0, 0.0)
    gt.add_estimate(0.0, 5.0, 0.0, 0.0)
    gt.localization_alive()
    assert gt.at(0.0) == ((1.0, 0.0, 0.0), "ground_truth")
    loc = EgoPoses("localization")
    loc.add_truth(0.0, 1.0, 0.0, 0.0)
    assert loc.at(0.0) == (None, "localization")
    auto = EgoPoses("auto")
    assert auto.current == "ground_truth" and auto.localization_alive() and auto.current == "localization"
    with pytest.raises(ValueError):
        EgoPoses("magic")


def test_wait_at_returns_a_pose_that_arrives_later_and_gives_up_after_the_timeout():
    p = EgoPoses("ground_truth")
    p.add_truth(0.0, 0.0, 0.0, 0.0)
    threading.Timer(0.05, p.add_truth, args=(0.1, 1.0, 0.0, 0.0)).start()
    t0 = time.monotonic()
    pose, _ = p.wait_at(0.1, timeout=2.0)
    assert pose == (1.0, 0.0, 0.0) and time.monotonic() - t0 < 1.0
    t0 = time.monotonic()
    assert p.wait_at(5.0, timeout=0.1)[0] is None and 0.09 <= time.monotonic() - t0 < 1.0


# ----------------------------------------------------------------------------- light worker


def test_light_worker_reads_the_red_light_and_answers_bad_images_with_counted_errors(world, camera, lights):
    pose = _before_stop(lights.recognizer.gate, 30.0)
    lights.poses.add_truth(0.05, *pose)
    img = _image(camera, world, pose)
    out = lights.handle(img, lambda: False)
    truth = {lid: _SIM[int(s)] for lid, s in zip(world.lights.ids, world.lights.state, strict=True)}
    assert out.status == "ok" and out.pose_source == "ground_truth" and out.tick == 1
    [ob] = out.observations
    assert truth[ob.signal] == "red" and out.state == "red" and ob.lane  # the scenario's light starts red
    assert 0 < out.latency < 5.0
    corrupt = msgspec.structs.replace(img, data=b"not a jpeg" + img.data[64:])
    wrong_size = msgspec.structs.replace(img, width=640)
    for bad, why in ((corrupt, "JPEG"), (wrong_size, "640")):
        err = lights.handle(bad, lambda: False)
        assert err.status == "error" and err.error.code == "invalid_value" and why in err.error.message
        assert err.state == "unknown" and err.observations == [] and err.tick == 1
    assert lights.stats["bad_images"] == 2
    assert lights.handle(img, lambda: False).state == "red", "the worker keeps answering"
    assert latency_stats(lights.latencies)["median_ms"] > 0


def test_light_worker_without_a_pose_answers_an_error(world, camera, lights):
    pose = _before_stop(lights.recognizer.gate, 30.0)
    out = lights.handle(_image(camera, world, pose, stamp=3.0), lambda: False)
    assert out.status == "error" and "no ego pose" in out.error.message and lights.stats["no_pose"] == 1


def test_newest_image_wins(world, camera, lights):
    pose = _before_stop(lights.recognizer.gate, 30.0)
    lights.on_image(_image(camera, world, pose, tick=1))
    lights.on_image(_image(camera, world, pose, tick=2))
    image, _received = lights.inbox.take(lambda: False)
    assert image.tick == 2 and lights.stats["dropped"] == 1 and lights.stats["images"] == 2


def test_a_new_route_rebuilds_the_recogniser(world, camera, lights):
    route = lights.route
    pose = _before_stop(lights.recognizer.gate, 30.0)
    lights.poses.add_truth(0.05, *pose)
    img = _image(camera, world, pose)
    lights.on_route(route)  # the same route again: nothing to rebuild
    assert lights.handle(img, lambda: False).state == "red" and lights.stats["routes"] == 1
    # A route that ends before the junction: no signalised entry ahead, the ego's light is 'off'.
    k = int(np.searchsorted(lights.recognizer.gate.s, lights.recognizer.gate.entries[0].s - 5.0))
    short = msgspec.structs.replace(route, x=route.x[:k], y=route.y[:k], lanes=route.lanes[:k])
    lights.on_route(short)
    out = lights.handle(img, lambda: False)
    assert lights.stats["routes"] == 2 and out.status == "ok" and out.state == "off" and out.observations == []
    lights.on_route(msgspec.structs.replace(route, x=[0.0], y=[0.0], lanes=["1:0:-1"]))  # unusable: kept
    assert lights.handle(img, lambda: False).state == "off" and lights.stats["routes"] == 2
    assert isinstance(lights.route, Route)


def test_missing_traffic_light_weights_fail_at_construction_naming_the_file(tmp_path):
    with pytest.raises(WeightsError, match=str(tmp_path / "nope")):
        LightWorker(PerceptionConfig(session="s1", lights_weights=str(tmp_path / "nope")))


# ----------------------------------------------------------------------------- config


def test_config_switches_and_defaults():
    base = {"session": "s1"}
    cfg = load_config(PerceptionConfig, SERVICE, env={}, overrides=base)
    assert (cfg.lidar, cfg.camera, cfg.pose_source) == (True, True, "auto")
    cfg = load_config(PerceptionConfig, SERVICE, env={"PAAS_PERCEPTION_CAMERA": "false"}, overrides=base)
    assert cfg.camera is False and cfg.lidar is True
    with pytest.raises(ConfigError, match="nothing to perceive"):
        load_config(PerceptionConfig, SERVICE, env={}, overrides={**base, "lidar": False, "camera": False})
    with pytest.raises(ConfigError, match="map_timeout_s"):
        load_config(PerceptionConfig, SERVICE, env={"PAAS_PERCEPTION_MAP_TIMEOUT_S": "0"}, overrides=base)
    assert math.isclose(cfg.startup_timeout_s, 60.0)
