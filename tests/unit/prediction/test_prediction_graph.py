"""Dense lane graph and its cache (paper Section III-D)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from services.prediction.graph import FOLLOW, build_dense_graph


def test_nodes_dense_and_lanes_contiguous(graph01):
    g = graph01
    assert g.n_nodes > 1000
    for li in range(len(g.lane_keys)):
        a, b = g.lane_first[li], g.lane_first[li + 1]
        assert np.all(g.lane[a:b] == li)
        gaps = np.hypot(np.diff(g.x[a:b]), np.diff(g.y[a:b]))
        assert gaps.max() <= g.step + 0.05


def test_edges_follow_map_lane_graph(town01, graph01):
    g = graph01
    for key, li in ((k, g.lane_index(k)) for k in g.lane_keys):
        expected = {g.lane_index(s) for s, d in town01.graph.succ[key].items() if d["kind"] == "follow"}
        assert set(g.lane_successors[li]) == expected
    # Connector edges join (nearly) coincident points.
    cross = g.lane[g.edge_src] != g.lane[g.edge_dst]
    assert np.all(g.edge_weight[cross] < 0.5)
    assert np.all(g.edge_kind == FOLLOW)


def test_cache_round_trip(town01, tmp_path):
    t0 = time.perf_counter()
    built = build_dense_graph(town01, cache_dir=tmp_path)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    loaded = build_dense_graph(town01, cache_dir=tmp_path)
    t_load = time.perf_counter() - t0
    print(f"Town01 dense graph: build {t_build * 1e3:.1f} ms, cache load {t_load * 1e3:.1f} ms")
    assert not built.from_cache and loaded.from_cache
    assert loaded.equals(built)
    assert list(tmp_path.glob("dense_*.npz"))
    assert t_build < 3.0
    # Another step is another cache entry.
    other = build_dense_graph(town01, 2.0, cache_dir=tmp_path)
    assert not other.from_cache and other.n_nodes < built.n_nodes


def test_corrupt_cache_is_rebuilt(town01, tmp_path):
    build_dense_graph(town01, cache_dir=tmp_path)
    (file,) = tmp_path.glob("dense_*.npz")
    file.write_bytes(b"not a zip")
    again = build_dense_graph(town01, cache_dir=tmp_path)
    assert not again.from_cache and again.n_nodes > 0


def test_env_cache_dir(town01, tmp_path, monkeypatch):
    monkeypatch.setenv("PAAS_CACHE_DIR", str(tmp_path / "env"))
    build_dense_graph(town01)
    assert list((tmp_path / "env").glob("dense_*.npz"))


def test_networkx_view(graph01):
    nxg = graph01.to_networkx()
    assert nxg.number_of_nodes() == graph01.n_nodes
    assert nxg.number_of_edges() == graph01.n_edges


def test_bad_step(town01):
    with pytest.raises(ValueError):
        build_dense_graph(town01, 0.0, use_cache=False)
