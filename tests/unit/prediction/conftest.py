"""Shared fixtures: Town01 (loaded once), its dense graph in a temporary cache, a Predictor."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest

from paas.maps import RoadMap, load_map
from schemas.session import Actor, EgoTruth, GroundTruth
from services.prediction import Predictor, build_dense_graph

# The read-only CARLA maps live in shared/maps/carla beside the repository root.
CARLA_DIR = Path(__file__).resolve().parents[3] / ".." / "shared" / "maps" / "carla"


@cache
def _load(name: str) -> RoadMap:
    return load_map(CARLA_DIR / f"{name}.xodr")


def _town_path(name: str) -> Path:
    path = CARLA_DIR / f"{name}.xodr"
    if not path.is_file():
        pytest.skip(f"CARLA map {name}.xodr not found in {CARLA_DIR.resolve()} (shared/maps/carla is absent)")
    return path


@pytest.fixture(scope="session")
def town01_path() -> Path:
    """Path of Town01.xodr (skips loudly when absent)."""
    return _town_path("Town01")


@pytest.fixture(scope="session")
def town01(town01_path) -> RoadMap:
    """Town01, parsed once per session."""
    return _load("Town01")


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    """A private prediction cache directory."""
    return tmp_path_factory.mktemp("prediction_cache")


@pytest.fixture(scope="session")
def graph01(town01, cache_dir):
    """Town01's dense graph (1 m)."""
    return build_dense_graph(town01, cache_dir=cache_dir)


@pytest.fixture(scope="session")
def predictor01(town01, graph01) -> Predictor:
    """A Predictor on Town01."""
    return Predictor(town01, graph=graph01)


@pytest.fixture(scope="session")
def frame():
    """``frame(*actors)`` -> GroundTruth holding the actors."""

    def make(*actors: Actor) -> GroundTruth:
        return GroundTruth(
            session="t", tick=0, stamp=0.0, ego=EgoTruth(x=0.0, y=0.0, yaw=0.0, v=0.0), actors=list(actors)
        )

    return make
