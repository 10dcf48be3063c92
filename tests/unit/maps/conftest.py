"""Shared fixtures for the map library tests: CARLA towns (loaded once) and small synthetic maps.

Helpers are exposed as fixtures (not imported from this file) so the tests work under any
pytest import mode and beside other test folders' conftest.py files.
"""

from __future__ import annotations

import textwrap
from functools import cache
from pathlib import Path

import pytest

from paas.maps import RoadMap, load_map

# The read-only CARLA maps live in shared/maps/carla beside the repository root.
CARLA_DIR = Path(__file__).resolve().parents[3] / ".." / "shared" / "maps" / "carla"


def _town_path(name: str) -> Path:
    """Path of a CARLA town, skipping the test loudly when it is not there."""
    path = CARLA_DIR / f"{name}.xodr"
    if not path.is_file():
        pytest.skip(f"CARLA map {name}.xodr not found in {CARLA_DIR.resolve()} (shared/maps/carla is absent)")
    return path


@cache
def _load(name: str) -> RoadMap:
    return load_map(_town_path(name))


@pytest.fixture(scope="session")
def town():
    """``town("Town01")`` -> RoadMap, parsed once per test session (skips if the map is absent)."""
    return _load


@pytest.fixture(scope="session")
def town_path():
    """``town_path("Town01")`` -> Path of the .xodr (skips if absent)."""
    return _town_path


@pytest.fixture(scope="session")
def xodr():
    """``xodr(roads_xml, junctions_xml="")`` -> a complete OpenDRIVE document string."""
    return xodr_document


@pytest.fixture(scope="session")
def road():
    """``road(road_id="1", ...)`` -> XML of a straight two-lane road (see straight_road)."""
    return straight_road


def xodr_document(roads: str, junctions: str = "", header_extra: str = "") -> str:
    """A complete OpenDRIVE document around road/junction XML snippets."""
    body = textwrap.dedent(roads).strip() + "\n" + textwrap.dedent(junctions).strip()
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<OpenDRIVE>\n'
        f'<header revMajor="1" revMinor="4" name="test" vendor="paas">{header_extra}</header>\n'
        f"{body}\n</OpenDRIVE>\n"
    )


def straight_road(
    road_id: str = "1",
    length: float = 100.0,
    *,
    x: float = 0.0,
    y: float = 0.0,
    hdg: float = 0.0,
    link: str = "",
    junction: str = "-1",
    width: float = 3.5,
    extra: str = "",
    attrs: str = "",
) -> str:
    """A straight road with one driving lane each side."""
    lane = (
        '<lane id="{id}" type="driving" level="false"><link>{links}</link>'
        f'<width sOffset="0" a="{width}" b="0" c="0" d="0"/></lane>'
    )
    return f"""
    <road id="{road_id}" length="{length}" junction="{junction}" {attrs}>
      <link>{link}</link>
      <planView><geometry s="0" x="{x}" y="{y}" hdg="{hdg}" length="{length}"><line/></geometry></planView>
      <lanes><laneSection s="0">
        <left>{lane.format(id=1, links="")}</left>
        <center><lane id="0" type="none" level="false"/></center>
        <right>{lane.format(id=-1, links="")}</right>
      </laneSection></lanes>
      {extra}
    </road>"""
