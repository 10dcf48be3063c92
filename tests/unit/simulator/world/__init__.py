"""Unit tests of the simulator world core (services.simulator.world)."""
