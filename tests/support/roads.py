"""Synthetic OpenDRIVE roads for unit tests: one straight road along +x with 3.5 m driving lanes."""

from __future__ import annotations

_LANE = '<lane id="{id}" type="driving" level="false"><link/><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>'


def straight_road_xodr(length: float, *, right_lanes: int = 2, left_lanes: int = 0, name: str = "straight") -> str:
    """A straight road of ``length`` m from the origin along +x: driving lanes -1..-right_lanes (eastbound)
    and, when asked, 1..left_lanes (westbound)."""
    left = "".join(_LANE.format(id=i) for i in range(left_lanes, 0, -1))
    right = "".join(_LANE.format(id=-i) for i in range(1, right_lanes + 1))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<OpenDRIVE>
<header revMajor="1" revMinor="4" name="{name}" vendor="paas"/>
<road id="1" length="{length}" junction="-1">
  <link/>
  <planView><geometry s="0" x="0" y="0" hdg="0" length="{length}"><line/></geometry></planView>
  <lanes><laneSection s="0">
    {f"<left>{left}</left>" if left_lanes else ""}
    <center><lane id="0" type="none" level="false"/></center>
    <right>{right}</right>
  </laneSection></lanes>
</road>
</OpenDRIVE>
"""
