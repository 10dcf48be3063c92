"""Optional lane-change edges and branches on a synthetic two-lane one-way road (paper Section III-D)."""

from __future__ import annotations

import numpy as np

from paas.maps import RoadMap, parse_xodr
from services.prediction.graph import LANE_CHANGE, build_dense_graph
from services.prediction.paths import branch_paths
from tests.support.roads import straight_road_xodr

XODR = straight_road_xodr(100, name="lc")


def test_lane_change_edges_and_paths(tmp_path):
    path = tmp_path / "lc.xodr"
    path.write_text(XODR)
    road_map = RoadMap(parse_xodr(path))
    off = build_dense_graph(road_map, cache_dir=tmp_path, map_text=XODR)
    assert not (off.edge_kind == LANE_CHANGE).any()
    g = build_dense_graph(road_map, cache_dir=tmp_path, map_text=XODR, lane_change_cost=15.0)
    lc = g.edge_kind == LANE_CHANGE
    assert lc.any() and np.all(g.edge_weight[lc] == 15.0)
    assert np.all(g.lane[g.edge_src[lc]] != g.lane[g.edge_dst[lc]])
    start = int(g.edge_src[lc][0])
    paths = branch_paths(g, start, 30.0, lane_change_probability=0.2)
    assert len(paths) == 2
    assert abs(sum(p.probability for p in paths) - 1.0) < 1e-9
    assert {len(set(p.lanes)) for p in paths} == {1, 2}
