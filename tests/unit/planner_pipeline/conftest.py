"""Fixtures of the pipeline tests: the CARLA towns come from tests/conftest.py (`town`)."""
