"""Ego poses by sim time, so each sweep is put into the map frame with the pose at its own `stamp_end`.

Ground truth and the localization estimate arrive on their own channels and at their own rates; a
sweep may arrive before or after the pose of its instant. :class:`PoseBuffer` keeps the last poses
and answers :meth:`PoseBuffer.at`: the exact pose, a linear interpolation between the two around the
stamp (yaw interpolated on the circle), or None when the stamp is newer than every pose (wait) or
older than the buffer (too late).

:class:`EgoPoses` holds one buffer per source and decides which one places a frame (`pose_source`):
`ground_truth`, `localization`, or `auto` (the default), which uses ground truth until the first
localization estimate arrives or a localization service is known to be alive, and the estimate from
then on (as the pipeline's `ego_source = auto` does); every answer names the source it used.
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from collections import deque
from collections.abc import Callable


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


class EgoPoses:
    """Ground-truth and estimated ego poses, and the rule choosing between them (thread-safe).

    `source` is "ground_truth", "localization" or "auto". With "auto" the estimate is used from the
    first estimate on (or after :meth:`localization_alive`); before that, ground truth.
    """

    def __init__(self, source: str = "auto", maxlen: int = 200) -> None:
        if source not in ("auto", "ground_truth", "localization"):
            raise ValueError(f"unknown pose source {source!r}")
        self.source = source
        self.use_estimate = source == "localization"
        self.truth = PoseBuffer(maxlen)
        self.estimate = PoseBuffer(maxlen)
        self.cond = threading.Condition()

    @property
    def current(self) -> str:
        """The source a frame would be placed with now: 'localization' or 'ground_truth'."""
        return "localization" if self.use_estimate else "ground_truth"

    def add_truth(self, stamp: float, x: float, y: float, yaw: float) -> None:
        with self.cond:
            self.truth.add(stamp, x, y, yaw)
            self.cond.notify_all()

    def add_estimate(self, stamp: float, x: float, y: float, yaw: float, ok: bool = True) -> bool:
        """Record an estimate (`ok` false: it only signals that localization runs); True when auto switched now."""
        with self.cond:
            switched = self._switch()
            if ok:
                self.estimate.add(stamp, x, y, yaw)
            self.cond.notify_all()
            return switched

    def localization_alive(self) -> bool:
        """A localization service is on the bus: auto switches to the estimate; True when it switched now."""
        with self.cond:
            switched = self._switch()
            self.cond.notify_all()
            return switched

    def _switch(self) -> bool:
        if self.source == "auto" and not self.use_estimate:
            self.use_estimate = True
            return True
        return False

    def at(self, stamp: float) -> tuple[tuple[float, float, float] | None, str]:
        """(pose at `stamp` or None, the source it comes from) without waiting."""
        with self.cond:
            source = self.current
            buf = self.estimate if self.use_estimate else self.truth
            return buf.at(stamp), source

    def wait_at(
        self, stamp: float, timeout: float, stopping: Callable[[], bool] = lambda: False
    ) -> tuple[tuple[float, float, float] | None, str]:
        """(pose at `stamp`, source), waiting up to `timeout` s for it to arrive; (None, source) when it does not."""
        deadline = time.monotonic() + timeout
        with self.cond:
            pose, source = self.at(stamp)
            while pose is None and not stopping() and (left := deadline - time.monotonic()) > 0:
                self.cond.wait(timeout=min(left, 0.05))
                pose, source = self.at(stamp)
            return pose, source
