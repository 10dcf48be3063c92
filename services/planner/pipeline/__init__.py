"""The planner's pipeline mode: the one place that turns the world into plan requests.

`core` is pure (map + route + GroundTruth in, PlanRequest out, no Zenoh); `service` is the thin
Zenoh adapter around it; `config` holds its settings and `cli` the `pipeline` sub-command.
Later services (localization, perception, prediction) only change where the core's inputs come from.
"""
