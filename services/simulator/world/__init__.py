"""The simulator's pure world core: ego, NPC traffic, pedestrians, traffic lights and scenarios.

No middleware imports; deterministic (same scenario + seed => bit-identical run).  Modules, one
concern each:

* :mod:`~services.simulator.world.vehicle`     - the ego's kinematic bicycle with actuator limits
* :mod:`~services.simulator.world.controller`  - pure pursuit + speed PID following AgentCommand trajectories
* :mod:`~services.simulator.world.network`     - flat, vectorised lane network over a paas.maps RoadMap
* :mod:`~services.simulator.world.traffic`     - NPC vehicles: IDM, junction rule, lights, signs, scripts
* :mod:`~services.simulator.world.pedestrians` - sidewalk walkers, crosswalk and scripted crossings
* :mod:`~services.simulator.world.lights`      - per-junction traffic-light controllers
* :mod:`~services.simulator.world.scenario`    - YAML scenario files: typed model, validated loader
* :mod:`~services.simulator.world.world`       - :class:`World`: one run, stepping and ground truth
* :mod:`~services.simulator.world.bench`       - step-time benchmark
"""

from services.simulator.world.scenario import Scenario, ScenarioError, load_scenario, load_scenarios, parse_scenario
from services.simulator.world.world import DT, World

__all__ = ["DT", "Scenario", "ScenarioError", "World", "load_scenario", "load_scenarios", "parse_scenario"]
