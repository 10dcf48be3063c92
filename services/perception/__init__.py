"""Perception: LiDAR moving-object detection and Kalman tracking (the paper's section III-C, S_mo).

Pure cores, no middleware: :mod:`~services.perception.detector` (classical: ground removal, BEV
clustering, L-shape fit), :mod:`~services.perception.tracker` (filterpy Kalman filter per track,
Hungarian association), :mod:`~services.perception.pipeline` (sweep -> detections -> tracks),
:mod:`~services.perception.scoring` (BEV IoU, AP, MOT metrics) and :mod:`~services.perception.bench`
(`paas bench perception`).
"""
