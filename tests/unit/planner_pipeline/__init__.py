"""Unit tests of the planner's pipeline mode (services.planner.pipeline)."""
