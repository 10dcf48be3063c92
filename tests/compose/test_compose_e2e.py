"""compose.yaml with real Docker (build, docker-compose up one scenario, checks, down): opt-in, skips loudly."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import pytest

from tests.compose import e2e

ENABLE = "PAAS_COMPOSE_E2E"


def _skip(reason: str) -> None:
    print(f"\nSKIPPED (compose end-to-end): {reason}", file=sys.stderr)
    pytest.skip(reason)


@pytest.mark.timeout(2400)
def test_compose_up_runs_one_recorded_scenario_end_to_end():
    if os.environ.get(ENABLE) != "1":
        _skip(f"the Docker end-to-end test runs only with {ENABLE}=1 (or: python -m tests.compose.e2e)")
    reason = e2e.docker_unavailable(start=True)
    if reason:
        _skip(f"Docker is not usable on this machine: {reason}")
    e2e.ensure_base_image()
    e2e.build(e2e.BASE_TAG)
    shortfall = e2e.disk_shortfall(planners=2)
    if shortfall:
        _skip(f"not enough disk for the containers: {shortfall}")
    with tempfile.TemporaryDirectory(prefix="paas-e2e-out-") as out:
        os.chmod(out, 0o777)  # the image runs as uid 10001
        run = e2e.up_one_scenario(Path(out), "red_light_queue", planners=2)
        problems = e2e.check(Path(out), run)
    assert not problems, "\n".join(problems) + "\n--- logs ---\n" + run["logs"][-6000:]
