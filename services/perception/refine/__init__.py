"""Two-stage LiDAR detector: the classical detector's boxes as proposals, re-scored and re-fitted by a
small point network (torch). See :mod:`.detector` for the whole chain, :mod:`.train` to train it."""
