"""Fixtures shared by every test folder: the CARLA towns, parsed once per session.

A test that needs a town skips loudly (naming the folder) when shared/maps/carla is absent.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from paas.maps import RoadMap
from paas.maps.towns import load_town
from paas.maps.towns import town_path as _town_file


def _path(name: str) -> Path:
    path = _town_file(name)
    if not path.is_file():
        pytest.skip(f"CARLA map {name}.xodr not found at {path} (shared/maps/carla is absent)")
    return path


@pytest.fixture(scope="session")
def town():
    """``town("Town01")`` -> RoadMap, parsed once per process (skips when the map is absent)."""

    def get(name: str) -> RoadMap:
        _path(name)
        return load_town(name)

    return get


@pytest.fixture(scope="session")
def town_path():
    """``town_path("Town01")`` -> Path of the .xodr (skips when absent)."""
    return _path
