"""Learned LiDAR detector: a compact PointPillars-style BEV network with a CenterPoint-style head.

Modules: :mod:`.pillars` (vectorised pillar voxelisation), :mod:`.model` (pillar feature net, BEV
backbone, heads), :mod:`.decode` (heatmap peaks -> boxes, circle NMS), :mod:`.targets` (training
targets and losses), :mod:`.weights` (npz + JSON weights, no pickle), :mod:`.detector` (the detector the
perception core calls), :mod:`.train` (``python -m services.perception.learned.train``).
"""
