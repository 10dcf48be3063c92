"""Scenario runs for perception offline work: the ego driven by the baseline agent, paused at every sweep.

:func:`drive` runs a scenario without the bus (:class:`~services.simulator.run.SimRun`) with the ego
following the baseline lane follower (the pipeline core + IDM, no planner: cheap and deterministic)
and yields the run at each LiDAR instant (every `1 / (rate_hz DT)` ticks). The benchmark and the
dataset generator read the world's ground truth there; the agent never sees perception output here.
"""

from __future__ import annotations

from collections.abc import Iterator


def drive(name: str, seed: int | None, seconds: float, rate_hz: float = 10.0) -> Iterator:
    """Yield the SimRun of scenario `name` (scenarios/<name>.yaml) at each sweep instant for `seconds`."""
    from services.planner.pipeline.agent import PipelineAgent
    from services.planner.pipeline.baseline import baseline_plan
    from services.planner.pipeline.core import CoreConfig, PipelineCore
    from services.simulator.run import SimRun
    from services.simulator.world import DT
    from services.simulator.world.scenario import SCENARIO_DIR, load_scenario

    sc = load_scenario(f"{SCENARIO_DIR}/{name}.yaml")
    run = SimRun(sc, seed, session=f"offline-{name.replace('_', '-')}")
    agent = PipelineAgent(PipelineCore(run.world.roadmap, run.route, CoreConfig(speed_cap=sc.speed_cap)), baseline_plan)
    every = max(round(1.0 / (rate_hz * DT)), 1)
    for _ in range(round(seconds / DT)):
        if run.finished:
            return
        run.advance(agent(run.ground_truth()))
        if run.world.tick % every == 0:
            yield run
