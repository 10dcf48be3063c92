"""Trajectory prediction service core (paper Section III-D, "Trajectory Prediction").

Pure, middleware-free pieces, one concern per module:

* :mod:`~services.prediction.graph`    - dense lane graph (nodes every ``step`` m) with an on-disk cache
* :mod:`~services.prediction.matching` - R-tree, heading-aware pose-to-node matching
* :mod:`~services.prediction.paths`    - BFS for branch paths of the travelled distance, branch probabilities
* :mod:`~services.prediction.rollout`  - vectorised pure-pursuit and constant-velocity rollouts
* :mod:`~services.prediction.predictor` - :class:`Predictor`: GroundTruth -> per-actor ``Prediction`` hypotheses
* :mod:`~services.prediction.bench`    - latency benchmark
"""

from services.prediction.graph import DenseLaneGraph, build_dense_graph
from services.prediction.matching import NodeMatcher
from services.prediction.predictor import Predictor

__all__ = ["DenseLaneGraph", "NodeMatcher", "Predictor", "build_dense_graph"]
