"""`paas bench perception` on a short run: the report is complete, JSON-able, and the baseline is sane."""

from __future__ import annotations

import json

import pytest

from services.perception.bench import evaluate, format_report


@pytest.mark.timeout(120)
def test_short_benchmark_run(town):
    town("Town01")
    res = evaluate(["junction_pedestrians"], None, 2.0)
    json.dumps(res)
    assert res["scenarios"] == {"junction_pedestrians": 20}
    ped, veh = res["detection"]["pedestrian"], res["detection"]["vehicle"]
    assert ped["positives"] > 100 and veh["positives"] > 10
    # Far below the measured full-run numbers (ped AP 0.85, vehicle AP 0.79): catches a broken pipeline.
    assert ped["ap"] > 0.6 and veh["ap"] > 0.4
    assert res["tracking"]["mota"] > 0.5 and res["tracking"]["position_rmse_m"] < 0.5
    text = format_report(res)
    assert "MOTA" in text and "50-infm" in text
