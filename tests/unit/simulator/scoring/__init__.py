"""Unit tests of the Leaderboard 1.0 scorer (services.simulator.scoring)."""
