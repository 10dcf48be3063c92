"""Ego poses by sim time, so each sweep is put into the map frame with the pose at its own `stamp_end`.

Ground truth and the localization estimate arrive on their own channels and at their own rates; a
sweep may arrive before or after the pose of its instant. :class:`PoseBuffer` keeps the last poses
and answers :meth:`PoseBuffer.at`: the exact pose, a linear interpolation between the two around the
stamp (yaw interpolated on the circle), or None when the stamp is newer than every pose (wait) or
older than the buffer (too late).
"""

from __future__ import annotations

import bisect
import math
from collections import deque


class PoseBuffer:
    """The last `maxlen` ego poses (stamp, x, y, yaw), ordered by stamp."""

    def __init__(self, maxlen: int = 200, tolerance: float = 1e-6) -> None:
        self.maxlen = maxlen
        self.tolerance = tolerance
        self._stamps: deque[float] = deque()
        self._poses: deque[tuple[float, float, float]] = deque()

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, stamp: float, x: float, y: float, yaw: float) -> None:
        """Record a pose; an older-than-newest stamp (a restarted session) clears the buffer first."""
        if not all(math.isfinite(v) for v in (stamp, x, y, yaw)):
            return
        if self._stamps and stamp < self._stamps[-1] - self.tolerance:
            self.clear()
        if self._stamps and abs(stamp - self._stamps[-1]) <= self.tolerance:
            self._poses[-1] = (x, y, yaw)
            return
        self._stamps.append(stamp)
        self._poses.append((x, y, yaw))
        while len(self._stamps) > self.maxlen:
            self._stamps.popleft()
            self._poses.popleft()

    def clear(self) -> None:
        self._stamps.clear()
        self._poses.clear()

    def at(self, stamp: float) -> tuple[float, float, float] | None:
        """The pose at `stamp` (exact or interpolated), None when outside the buffered span."""
        st = self._stamps
        if not st or stamp > st[-1] + self.tolerance or stamp < st[0] - self.tolerance:
            return None
        i = bisect.bisect_left(st, stamp - self.tolerance)
        if abs(st[i] - stamp) <= self.tolerance:
            return self._poses[i]
        (x0, y0, h0), (x1, y1, h1) = self._poses[i - 1], self._poses[i]
        f = (stamp - st[i - 1]) / (st[i] - st[i - 1])
        dh = (h1 - h0 + math.pi) % (2 * math.pi) - math.pi
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0), h0 + f * dh
