"""Where the CARLA towns live, and each town's RoadMap parsed once per process.

The read-only OpenDRIVE files are in `shared/maps/carla` beside the repository (as laid out for
development and CI), or in the folder `$PAAS_MAPS_DIR` names (deployments, other layouts).
"""

from __future__ import annotations

import os
from pathlib import Path

from paas.maps.roadmap import RoadMap, load_map

_DEFAULT_MAPS = Path(__file__).resolve().parents[2] / ".." / "shared" / "maps" / "carla"
_MAP_CACHE: dict[str, RoadMap] = {}


def maps_dir() -> Path:
    """Folder of the CARLA .xodr towns: $PAAS_MAPS_DIR, else shared/maps/carla beside the repository."""
    env = os.environ.get("PAAS_MAPS_DIR")
    return Path(env) if env else _DEFAULT_MAPS.resolve()


def town_path(town: str) -> Path:
    """Path of a town's .xodr file (``Town01`` -> maps_dir()/Town01.xodr; a path is used as given)."""
    p = Path(town)
    if p.suffix == ".xodr":
        return p
    return maps_dir() / f"{town}.xodr"


def load_town(town: str) -> RoadMap:
    """The town's RoadMap, parsed once per process (raises FileNotFoundError when absent)."""
    path = town_path(town)
    key = str(path.resolve())
    if key not in _MAP_CACHE:
        if not path.is_file():
            raise FileNotFoundError(f"map {path} not found (set PAAS_MAPS_DIR to the folder of the CARLA .xodr files)")
        _MAP_CACHE[key] = load_map(path)
    return _MAP_CACHE[key]
