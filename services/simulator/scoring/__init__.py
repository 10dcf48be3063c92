"""CARLA Leaderboard 1.0 scoring of a simulated drive (pure library, no middleware).

:class:`ScoreKeeper` takes the ``Route`` and the ``RoadMap``, is fed one ``GroundTruth``
per 0.05 s tick and produces ``Metrics``: route completion (RC), infraction penalty (IP),
driving score DS = RC x IP, and the infractions as the Leaderboard records them.
:mod:`.report` aggregates routes (means, infractions per km), writes the Leaderboard's
results JSON and prints the paper's Table I.

Modules: :mod:`.geometry` (boxes, segments, route polyline), :mod:`.mapview` (CARLA map
queries over paas.maps), :mod:`.rules` (penalties and one state machine per Leaderboard
criterion), :mod:`.keeper`, :mod:`.report`.  Rules are documented where implemented,
with the Leaderboard / scenario_runner source each follows.
"""

from .keeper import ScoreKeeper
from .report import aggregate, format_table, infractions_per_km, print_table, results_json
from .rules import PENALTIES, route_timeout

__all__ = [
    "PENALTIES",
    "ScoreKeeper",
    "aggregate",
    "format_table",
    "infractions_per_km",
    "print_table",
    "results_json",
    "route_timeout",
]
