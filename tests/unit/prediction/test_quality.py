"""Prediction quality bench: metric functions on hand-made trajectories, a tiny scenario run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.planner import Prediction
from services.prediction.quality import (
    METRICS,
    MODELS,
    SPLITS,
    ade_fde,
    aggregate,
    brier_nll,
    constant_velocity_xy,
    evaluate,
    format_table,
    main,
    score,
)

# dt = 1 s: sample k is t = k s, so the 3 s / 5 s horizons are samples 3 and 5.
TRUTH = np.column_stack([np.arange(6.0), np.zeros(6)])
A = np.column_stack([np.arange(6.0), [0, 1, 1, 1, 1, 1]])  # 1 m off from t = 1 s on
B = np.column_stack([np.arange(6.0), [0, 0, 0, 0.5, 1, 3]])  # exact, then drifting


def test_ade_fde_by_hand():
    assert ade_fde(A, TRUTH, 3) == pytest.approx((1.0, 1.0))
    assert ade_fde(B, TRUTH, 3) == pytest.approx((0.5 / 3, 0.5))
    assert ade_fde(B, TRUTH, 5) == pytest.approx((4.5 / 5, 3.0))
    with pytest.raises(ValueError):
        ade_fde(A[:3], TRUTH, 3)


def test_score_most_likely_min_and_calibration():
    m = score([(0.7, A), (0.3, B)], TRUTH, dt=1.0)
    assert set(m) == set(METRICS)
    # The most likely hypothesis is A.
    assert m["ade3"] == pytest.approx(1.0) and m["fde3"] == pytest.approx(1.0)
    assert m["ade5"] == pytest.approx(1.0) and m["fde5"] == pytest.approx(1.0)
    # Minima over hypotheses, each metric on its own.
    assert m["min_ade3"] == pytest.approx(0.5 / 3) and m["min_fde3"] == pytest.approx(0.5)
    assert m["min_ade5"] == pytest.approx(0.9) and m["min_fde5"] == pytest.approx(1.0)
    assert m["miss"] == 0.0
    # B is closest at 3 s, so it "came true": Brier (0.7-0)^2 + (0.3-1)^2, NLL -ln 0.3.
    assert m["brier"] == pytest.approx(0.98) and m["nll"] == pytest.approx(-math.log(0.3))


def test_score_accepts_predictions_and_counts_misses():
    off = Prediction(probability=1.0, dt=1.0, x=list(np.arange(6.0)), y=[0, 1, 2, 3, 4, 5], yaw=[0.0] * 6)
    m = score([off], TRUTH, dt=1.0)
    assert m["fde3"] == pytest.approx(3.0) and m["min_fde3"] == pytest.approx(3.0)
    assert m["miss"] == 1.0  # minFDE@3 = 3 m > 2 m
    assert m["brier"] == 0.0 and m["nll"] == pytest.approx(0.0)
    # Finer sampling: dt = 0.5 -> 3 s is sample 6.
    t = np.arange(11) * 0.5
    truth = np.column_stack([t, np.zeros(11)])
    pred = np.column_stack([t, 0.1 * t])
    assert score([(1.0, pred)], truth, dt=0.5)["fde3"] == pytest.approx(0.3)


def test_brier_renormalises():
    assert brier_nll([2.0, 2.0], 0) == pytest.approx((0.5, math.log(2)))
    assert brier_nll([1.0, 0.0], 1)[0] == pytest.approx(2.0)
    assert brier_nll([1.0, 0.0], 1)[1] == pytest.approx(-math.log(1e-6))


def test_constant_velocity_and_aggregate():
    xy = constant_velocity_xy(1.0, 2.0, math.pi / 2, 2.0, 3, 0.5)
    np.testing.assert_allclose(xy, [[1, 2], [1, 3], [1, 4], [1, 5]], atol=1e-12)
    np.testing.assert_allclose(constant_velocity_xy(0, 0, 0, -1.0, 2, 1.0), np.zeros((3, 2)))
    rows = [score([(1.0, A)], TRUTH, 1.0), score([(1.0, TRUTH)], TRUTH, 1.0)]
    agg = aggregate(rows)
    assert agg["n"] == 2 and agg["fde3"] == pytest.approx(0.5) and agg["miss"] == 0.0
    assert math.isnan(aggregate([])["fde3"])


def test_tiny_run(town, capsys):
    town("Town01")  # skips loudly when shared/maps/carla is absent
    report = evaluate(["red_light_queue"], seconds=2.0)
    assert report["samples"] > 0
    for model in MODELS:
        for split in SPLITS:
            assert split in report["rows"][model]
        row = report["rows"][model]["all"]
        assert row["n"] == report["samples"]
        assert all(math.isfinite(row[m]) for m in METRICS), row
    assert report["rows"]["cv"]["all"]["brier"] == 0.0
    assert math.isfinite(report["latency"]["median_ms"]) and report["latency"]["frames"] == 2
    assert set(report["targets"]) == {"junction_min_fde3_m", "junction_min_fde3_vs_cv_fde3", "miss_rate"}
    assert "latency" in format_table(report)
    assert main(["--json", "--scenarios", "red_light_queue", "--seconds", "1"]) == 0
    assert '"rows"' in capsys.readouterr().out
