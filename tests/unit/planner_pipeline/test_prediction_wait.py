"""The pipeline adapter plans a frame on the PredictionSet of that frame's stamp (lockstep), waiting a
bounded time for it, as the in-process loop does; no wait before any set arrived or in real time."""

from __future__ import annotations

import threading
import time

from schemas.session import EgoTruth, GroundTruth, PredictionSet
from services.planner.pipeline.config import PipelineConfig
from services.planner.pipeline.service import Pipeline


def _gt(stamp: float) -> GroundTruth:
    return GroundTruth(session="s", tick=round(stamp / 0.05), stamp=stamp, ego=EgoTruth(x=0.0, y=0.0, yaw=0.0, v=0.0))


def _ps(stamp: float) -> PredictionSet:
    return PredictionSet(session="s", tick=round(stamp / 0.05), stamp=stamp)


def _pipeline(wait: float) -> Pipeline:
    return Pipeline(PipelineConfig(session="s", prediction_wait_s=wait), runtime=None)


def test_waits_for_the_set_of_the_planned_frame():
    p = _pipeline(2.0)
    p._on_predictions(_ps(1.0))
    threading.Timer(0.2, p._on_predictions, args=(_ps(1.05),)).start()
    t0 = time.perf_counter()
    _, stamp = p._latest_predictions(_gt(1.05))
    took = time.perf_counter() - t0
    assert stamp == 1.05 and 0.15 < took < 1.5, (stamp, took)
    assert p.predictions_late == 0


def test_falls_back_to_the_newest_set_after_the_wait():
    p = _pipeline(0.1)
    p._on_predictions(_ps(1.0))
    t0 = time.perf_counter()
    _, stamp = p._latest_predictions(_gt(1.05))
    assert stamp == 1.0 and time.perf_counter() - t0 >= 0.09
    assert p.predictions_late == 1


def test_no_wait_before_any_set_nor_in_real_time_nor_for_a_newer_set():
    p = _pipeline(5.0)
    t0 = time.perf_counter()
    assert p._latest_predictions(_gt(1.0)) is None  # no prediction service seen: constant velocity
    p._on_predictions(_ps(0.5))
    p.lockstep = False
    assert p._latest_predictions(_gt(1.0))[1] == 0.5
    p.lockstep = True
    p._on_predictions(_ps(1.5))
    assert p._latest_predictions(_gt(1.0)) is None  # a set newer than the frame is not used for it
    assert time.perf_counter() - t0 < 1.0
