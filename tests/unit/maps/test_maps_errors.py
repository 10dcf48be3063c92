"""Malformed maps fail with MapError naming the element and the source line."""

from __future__ import annotations

import pytest

from paas.maps import MapError, parse_xodr


def _line_of(doc: str, needle: str) -> int:
    return next(i for i, line in enumerate(doc.splitlines(), start=1) if needle in line)


def test_bad_xml_reports_line(xodr, road):
    doc = xodr(road()).replace("</planView>", "</planVeiw>")
    with pytest.raises(MapError) as err:
        parse_xodr(doc)
    assert err.value.line == _line_of(doc, "</planVeiw>")
    assert "malformed XML" in str(err.value)
    assert f":{err.value.line}:" in str(err.value)


def test_missing_required_attribute_names_element_and_line(xodr, road):
    doc = xodr(road()).replace('hdg="0.0" ', "")
    with pytest.raises(MapError) as err:
        parse_xodr(doc)
    assert err.value.element == "geometry"
    assert err.value.line == _line_of(doc, "<geometry")
    assert "<geometry>" in str(err.value) and "'hdg'" in str(err.value)


def test_unknown_geometry_names_element_and_line(xodr, road):
    doc = xodr(road()).replace("<line/>", "<clothoid2/>")
    with pytest.raises(MapError, match=r"<clothoid2>: unknown geometry type") as err:
        parse_xodr(doc)
    assert err.value.line == _line_of(doc, "<clothoid2/>")


def test_non_numeric_attribute(xodr, road):
    doc = xodr(road()).replace('length="100.0" junction', 'length="long" junction')
    with pytest.raises(MapError, match=r"<road>: attribute 'length'='long' is not a number"):
        parse_xodr(doc)


def test_dangling_road_link(xodr, road):
    link = '<successor elementType="road" elementId="99" contactPoint="start"/>'
    doc = xodr(road(link=link))
    with pytest.raises(MapError, match="unknown road '99'") as err:
        parse_xodr(doc)
    assert err.value.element == "successor"
    assert err.value.line == _line_of(doc, "<successor")


def test_missing_file_and_wrong_root(tmp_path):
    with pytest.raises(MapError, match="cannot read map file"):
        parse_xodr(tmp_path / "nope.xodr")
    with pytest.raises(MapError, match="root element must be <OpenDRIVE>"):
        parse_xodr("<html/>")
