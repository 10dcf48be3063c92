"""Fixtures of the map library tests: small synthetic maps (the CARLA towns come from tests/conftest.py).

Helpers are exposed as fixtures (not imported from this file) so the tests work under any
pytest import mode and beside other test folders' conftest.py files.
"""

from __future__ import annotations

import textwrap

import pytest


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
