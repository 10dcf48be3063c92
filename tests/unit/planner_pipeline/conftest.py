"""CARLA towns for the pipeline tests, parsed once per session; a test skips loudly when a town is absent."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest

from paas.maps import RoadMap, load_map

# The read-only CARLA maps live in shared/maps/carla beside the repository root.
CARLA_DIR = Path(__file__).resolve().parents[3] / ".." / "shared" / "maps" / "carla"


@cache
def _load(name: str) -> RoadMap:
    return load_map(CARLA_DIR / f"{name}.xodr")


@pytest.fixture(scope="session")
def town():
    """``town("Town01")`` -> RoadMap (cached); skips when shared/maps/carla lacks the town."""

    def get(name: str) -> RoadMap:
        path = CARLA_DIR / f"{name}.xodr"
        if not path.is_file():
            pytest.skip(f"CARLA map {name}.xodr not found in {CARLA_DIR.resolve()} (shared/maps/carla is absent)")
        return _load(name)

    return get
