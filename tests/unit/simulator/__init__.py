"""Unit tests of the simulator service."""
