"""The optimised prediction core predicts what the pre-optimisation core predicted.

tests/unit/prediction/data holds 15 ground-truth frames (synthetic Town01 frames with vehicles
exactly on graph nodes, and frames of the five default quality scenarios on Town01, Town06 and
Town10HD, two with vehicles changing lanes) and a reference core's predictions of them (first the
core before the latency work of issue #4, commit b9463e8; re-recorded when leaders started to keep
their observed acceleration), for the default options and three variants (no interaction model, no
turn weighting, lane-change edges); see equivalence_frames.py. Hypothesis count, order, owner and the stats counters must match
exactly; probabilities to 1e-9, trajectories to 2e-4 m / rad (they are stored as float32).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from paas.maps.towns import load_town
from services.prediction.predictor import Predictor
from tests.unit.prediction.equivalence_frames import GOLDEN, STATS, VARIANTS, cases, load_frames, summarise

FRAMES = load_frames()
CASES = cases(FRAMES)
WANT_STATS = json.loads(STATS.read_text())


@pytest.fixture(scope="module")
def golden():
    with np.load(GOLDEN, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def predictors(cache_dir):
    made: dict[tuple[str, str], Predictor] = {}

    def get(variant: str, town: str) -> Predictor:
        if (variant, town) not in made:
            try:
                road_map = load_town(town)
            except FileNotFoundError as exc:
                pytest.skip(str(exc))
            made[variant, town] = Predictor(road_map, cache_dir=str(cache_dir), **VARIANTS[variant])
        return made[variant, town]

    return get


def test_the_case_set_is_the_recorded_one():
    assert sorted(name for name, _, _ in CASES) == sorted(WANT_STATS)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("repeat", [1, 2], ids=["first", "again"])
def test_predictions_match_the_recorded_ones(golden, predictors, repeat):
    for name, variant, frame in CASES:
        p = predictors(variant, frame.town)
        for _ in range(repeat):  # "again": a second call on the same frame (caches warm)
            got = summarise(p.predict(frame.gt))
        assert dict(p.stats) == WANT_STATS[name], name
        assert got["ids"].tolist() == golden[f"{name}|ids"].tolist(), name
        np.testing.assert_array_equal(got["dts"], golden[f"{name}|dts"], err_msg=name)
        np.testing.assert_allclose(got["probs"], golden[f"{name}|probs"], rtol=0, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(got["traj"], golden[f"{name}|traj"], rtol=0, atol=2e-4, err_msg=name)
