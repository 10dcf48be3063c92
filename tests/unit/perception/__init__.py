"""Unit tests of the perception core (services.perception)."""
