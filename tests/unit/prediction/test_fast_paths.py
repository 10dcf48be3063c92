"""The batched, cached forms of the prediction core's per-vehicle steps give the plain forms' answers.

* :class:`~services.prediction.paths.PathSearch` (search trees cached per start node, pruned and
  weighted for all vehicles at once) == :func:`~services.prediction.paths.branch_paths`, bit for bit,
  including the lane-change roots and the ``max_expansions`` fall-back;
* :class:`~services.prediction.matching.NodeMatcher` (uniform grid) == the nearest node found by
  querying an R-tree of the nodes, distance ties going to the R-tree's order;
* :func:`~services.prediction.rollout.travelled_many` / :func:`padded_flat` == their scalar / list forms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import rtree.index

from paas.maps import RoadMap, parse_xodr
from services.prediction.graph import build_dense_graph
from services.prediction.matching import NodeMatcher
from services.prediction.paths import PathSearch, branch_paths
from services.prediction.rollout import padded_flat, padded_paths, travelled, travelled_many
from tests.unit.prediction.test_prediction_graph_lc import XODR


def _same(got, want) -> bool:
    return len(got) == len(want) and all(
        np.array_equal(p.nodes, q.nodes)
        and p.length == q.length
        and p.probability == q.probability
        and p.lanes == q.lanes
        for p, q in zip(got, want, strict=True)
    )


@pytest.mark.parametrize("turn_weighting", [True, False])
def test_path_search_is_branch_paths(graph01, turn_weighting):
    g = graph01
    search = PathSearch(g, turn_weighting=turn_weighting, max_paths=6, bucket=25.0)
    rng = np.random.default_rng(7)
    for _ in range(4):  # later rounds reuse (and prune) cached trees
        starts = rng.integers(0, g.n_nodes, 40)
        dist = np.r_[rng.uniform(-5.0, 140.0, 38), 0.0, 25.0]  # incl. no distance, exactly a bucket edge
        speed = rng.uniform(0.0, 20.0, 40)
        batch = search.batch(starts, dist, speed)
        assert np.all(np.diff(batch.owner) >= 0)
        for k in range(40):
            want = branch_paths(
                g, int(starts[k]), float(dist[k]), speed=float(speed[k]), turn_weighting=turn_weighting, max_paths=6
            )
            assert _same(batch.paths_of(k), want), k
    assert len(search._trees) <= search.max_trees


def test_path_search_lane_changes_and_expansion_limit(tmp_path, graph01):
    path = tmp_path / "lc.xodr"
    path.write_text(XODR)
    g = build_dense_graph(RoadMap(parse_xodr(path)), cache_dir=tmp_path, map_text=XODR, lane_change_cost=15.0)
    search = PathSearch(g, lane_change_probability=0.2)
    starts = np.arange(0, g.n_nodes, 7)
    batch = search.batch(starts, np.full(len(starts), 30.0), np.full(len(starts), 8.0))
    for k, start in enumerate(starts.tolist()):
        assert _same(batch.paths_of(k), branch_paths(g, start, 30.0, speed=8.0, lane_change_probability=0.2))
    assert any(len(set(p.lanes)) == 2 for k in range(len(starts)) for p in batch.paths_of(k))
    # A tree needing more expansions than allowed falls back to the plain search (same truncation).
    tight = PathSearch(graph01, max_expansions=2)
    rng = np.random.default_rng(3)
    starts, dist = rng.integers(0, graph01.n_nodes, 30), rng.uniform(50.0, 200.0, 30)
    batch = tight.batch(starts, dist, np.full(30, 5.0))
    assert any(not t.exact for t in tight._trees.values())
    for k in range(30):
        want = branch_paths(graph01, int(starts[k]), float(dist[k]), speed=5.0, max_expansions=2)
        assert _same(batch.paths_of(k), want), k


def _rtree_match(g, tree, x, y, yaw, r, max_dh):
    """The nearest node by an R-tree box query, distance ties in the R-tree's answer order."""
    ids = np.array(list(tree.intersection((x - r, y - r, x + r, y + r))), np.int64)
    if not len(ids):
        return None
    d2 = (g.x[ids] - x) ** 2 + (g.y[ids] - y) ** 2
    dh = np.abs(np.angle(np.exp(1j * (g.heading[ids] - yaw))))
    good = (d2 <= r * r) & (dh <= max_dh)
    if not good.any():
        return None
    ids, d2 = ids[good], d2[good]
    return int(ids[np.argmin(d2)])  # argmin: the first of equal distances


@pytest.mark.parametrize("radius", [2.0, 5.0])
def test_grid_matcher_is_the_rtree_match(graph01, radius):
    g = graph01
    props = rtree.index.Property()
    props.dimension = 2
    tree = rtree.index.Index(
        ((i, (x, y, x, y), None) for i, (x, y) in enumerate(zip(g.x, g.y, strict=True))), properties=props
    )
    m = NodeMatcher(g, max_distance=radius)
    rng = np.random.default_rng(11)
    q = rng.integers(0, g.n_nodes, 400)
    # Off-node poses, poses exactly on nodes (coincident lane-end / lane-start nodes tie), far away.
    x = np.r_[g.x[q] + rng.normal(0.0, 2.0, 400), g.x[q], -1e4]
    y = np.r_[g.y[q] + rng.normal(0.0, 2.0, 400), g.y[q], 0.0]
    yaw = np.r_[g.heading[q] + rng.normal(0.0, 0.7, 400), g.heading[q], 0.0]
    got = m.match_many(x, y, yaw)
    want = [_rtree_match(g, tree, *p, radius, math.radians(60.0)) for p in zip(x, y, yaw, strict=True)]
    assert got == want
    assert sum(w is None for w in want) > 0 and sum(w is not None for w in want) > 400
    ties = sum(1 for i in q.tolist() if np.sum((g.x == g.x[i]) & (g.y == g.y[i])) > 1)
    assert ties > 0  # the tie-break was exercised
    assert m.match(math.nan, 0.0, 0.0) is None
    assert np.array_equal(m.match_indices(x[:3], y[:3], yaw[:3]), [-1 if w is None else w for w in want[:3]])


def test_travelled_many_and_padded_flat_are_the_scalar_forms():
    rng = np.random.default_rng(0)
    v, a = rng.uniform(-1.0, 45.0, 500), rng.uniform(-5.0, 5.0, 500)
    a[::5] = 0.0
    want = [travelled(float(p), float(q), 4.0) for p, q in zip(v, a, strict=True)]
    assert travelled_many(v, a, 4.0).tolist() == want
    px = [rng.normal(size=n).cumsum() for n in (1, 2, 7, 30)]
    py = [rng.normal(size=len(p)).cumsum() for p in px]
    X, Y, lens = padded_paths(px, py, 1.0, extra=5)
    X2, Y2, lens2 = padded_flat(np.concatenate(px), np.concatenate(py), np.array([len(p) for p in px]), 1.0, extra=5)
    assert np.array_equal(X, X2) and np.array_equal(Y, Y2) and np.array_equal(lens, lens2)
    assert X.shape == (4, 35) and np.allclose(np.diff(X[3, 29:]) ** 2 + np.diff(Y[3, 29:]) ** 2, 1.0)
