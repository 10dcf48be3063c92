"""``paas map stats``: registered on a parent parser, handler called directly."""

from __future__ import annotations

import argparse
import json

import pytest

from paas.maps.cli import register


def _run(argv):
    parser = argparse.ArgumentParser(prog="paas")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_stats_json_for_town01(capsys, town_path):
    assert _run(["map", "stats", str(town_path("Town01")), "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["driving_km"] == pytest.approx(6.42, rel=0.02)
    assert stats["all_lanes_km"] == pytest.approx(17.41, rel=0.02)
    assert stats["signals_by_kind"] == {"traffic_light": 36}
    assert stats["signals_by_type"] == {"1000001": 36}
    assert stats["crosswalks"] == 0
    assert stats["junctions"] == 12
    assert stats["lanes_by_type"]["driving"] == 124
    assert stats["lat_0"] == 0.0 and "+proj=tmerc" in stats["geo_reference"]


def test_stats_text(tmp_path, capsys, xodr, road):
    path = tmp_path / "tiny.xodr"
    path.write_text(xodr(road()))
    assert _run(["map", "stats", str(path)]) == 0
    out = capsys.readouterr().out
    assert "driving 0.200" in out and "crosswalks     0" in out


def test_stats_on_malformed_map_exits_2(tmp_path, capsys, xodr, road):
    path = tmp_path / "bad.xodr"
    path.write_text(xodr(road()).replace("<line/>", "<circle/>"))
    assert _run(["map", "stats", str(path)]) == 2
    err = capsys.readouterr().err
    assert "bad.xodr:" in err and "<circle>" in err


def test_map_needs_a_subcommand():
    with pytest.raises(SystemExit):
        _run(["map"])
