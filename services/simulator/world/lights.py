"""Traffic-light controllers, one per junction, cycling green/yellow/red like CARLA's defaults.

Grouping rule: the map's traffic lights are grouped by the junction their controlled lanes lie in;
within a junction, lights whose approach directions (heading of the controlled lane where it enters
the junction) are parallel or opposite within 35 degrees form one *phase group* (the two opposite
approaches of a road).  Groups take turns: group k is green for ``green`` s, yellow for ``yellow`` s,
then ``all_red`` s of clearance, then the next group; a light is red whenever its group is not
active.  So lights of crossing approaches are never green (or yellow) together, while opposite
approaches share the green, which makes their left turns unprotected.  A junction with a single group
gets a phantom second group, so its lights still turn red.  Each junction starts at a random point
of its cycle (from the scenario's seeded generator) unless an override fixes it.

Stop lines (:class:`schemas.session.TrafficLight` ``stop_x/stop_y``): one point per controlled lane,
where a junction connector starts (its entry) or, for a controlled lane outside a junction, the lane
point at the signal's road s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from schemas.session import TrafficLight
from services.simulator.world.network import LaneNetwork

GREEN, YELLOW, RED, OFF = 0, 1, 2, 3
STATE_NAMES = ("green", "yellow", "red", "off")
_PARALLEL = math.sin(math.radians(35.0))


@dataclass(frozen=True)
class LightTiming:
    """Phase durations of one junction's controller, seconds."""

    green: float = 10.0
    yellow: float = 3.0
    all_red: float = 0.0


@dataclass(frozen=True)
class LightOverride:
    """A scenario's change to one junction: timing, and the state a light's group starts in.

    ``signal`` names a traffic light by id, or ``at`` picks the light whose stop line is nearest to the
    point; ``start``/``elapsed`` put that light's group at ``elapsed`` s into ``start``; ``hold``
    freezes the junction in its starting state.
    """

    signal: str | None = None
    at: tuple[float, float] | None = None
    green: float | None = None
    yellow: float | None = None
    all_red: float | None = None
    start: str | None = None
    elapsed: float = 0.0
    hold: bool = False


class LightController:
    """All traffic lights of a map with their per-junction phase plans (see module doc)."""

    def __init__(
        self,
        net: LaneNetwork,
        rng: np.random.Generator,
        timing: LightTiming | None = None,
        overrides: tuple[LightOverride, ...] | list[LightOverride] = (),
    ) -> None:
        timing = timing or LightTiming()
        roadmap = net.roadmap
        self.net = net
        signals = [s for s in roadmap.signals if s.kind == "traffic_light"]
        self.signals = signals
        n = len(signals)
        self.ids = [s.id for s in signals]
        junction_of: list[str] = []
        heading: list[float] = []
        self.stop_x: list[list[float]] = []
        self.stop_y: list[list[float]] = []
        self.lane_names: list[list[str]] = []
        light_of_lane = np.full(net.n, -1, dtype=np.int64)
        for li, sig in enumerate(signals):
            conns = net.governed_connectors(sig.controlled_lanes)
            for c in conns:
                if light_of_lane[c] < 0:
                    light_of_lane[c] = li
            junction_of.append(net.junction[conns[0]] if conns else f"signal:{sig.id}")
            heading.append(float(net.H[net.start[conns[0]]]) if conns else sig.heading + math.pi)
            xs, ys, names = [], [], []
            for key in sig.controlled_lanes:
                i = net.index.get(key)
                if i is None:
                    continue
                if net.in_junction[i]:
                    xs.append(float(net.X[net.start[i]]))
                    ys.append(float(net.Y[net.start[i]]))
                else:
                    lane = net.lanes[i]
                    k = int(np.argmin(np.abs(lane.s - sig.placement.s))) if key.road == sig.road else 0
                    xs.append(float(lane.x[k]))
                    ys.append(float(lane.y[k]))
                names.append(f"{key.road}:{key.section}:{key.lane}")
            self.stop_x.append(xs)
            self.stop_y.append(ys)
            self.lane_names.append(names)
        self.light_of_lane = light_of_lane
        self.heading = np.array(heading)
        # Phase groups per junction (signals in map order, so the grouping is deterministic).
        self.junctions: list[str] = list(dict.fromkeys(junction_of))
        jidx = {j: k for k, j in enumerate(self.junctions)}
        self.junction_index = np.array([jidx[j] for j in junction_of], dtype=np.int64)
        group = np.zeros(n, dtype=np.int64)
        self.group_count = np.zeros(len(self.junctions), dtype=np.int64)
        for j in range(len(self.junctions)):
            members = np.nonzero(self.junction_index == j)[0]
            reps: list[float] = []
            for li in members:
                h = self.heading[li]
                for g, rh in enumerate(reps):
                    if abs(math.sin(h - rh)) < _PARALLEL:
                        group[li] = g
                        break
                else:
                    group[li] = len(reps)
                    reps.append(h)
            self.group_count[j] = max(2, len(reps))
        self.group = group
        nj = len(self.junctions)
        self.green = np.full(nj, timing.green)
        self.yellow = np.full(nj, timing.yellow)
        self.all_red = np.full(nj, timing.all_red)
        self.hold = np.zeros(nj, dtype=bool)
        cycle = self.group_count * (self.green + self.yellow + self.all_red)
        self.offset = rng.uniform(0.0, 1.0, nj) * cycle
        for ov in overrides:
            self._apply(ov)
        self.state = np.full(n, OFF, dtype=np.int8)
        self.update(0.0)

    def find(self, *, signal: str | None = None, at: tuple[float, float] | None = None) -> int:
        """Index of a light by signal id, or of the light whose stop line is nearest to ``at``."""
        if signal is not None:
            if signal not in self.ids:
                raise KeyError(f"no traffic light with id {signal!r}")
            return self.ids.index(signal)
        if at is None or not self.ids:
            raise KeyError("no traffic light to pick")
        best, best_d = -1, math.inf
        for li in range(len(self.ids)):
            xs = self.stop_x[li] or [self.signals[li].x]
            ys = self.stop_y[li] or [self.signals[li].y]
            d = min(math.hypot(x - at[0], y - at[1]) for x, y in zip(xs, ys, strict=True))
            if d < best_d:
                best, best_d = li, d
        return best

    def _period(self, j: int) -> float:
        return float(self.green[j] + self.yellow[j] + self.all_red[j])

    def _apply(self, ov: LightOverride) -> None:
        li = self.find(signal=ov.signal, at=ov.at)
        j = int(self.junction_index[li])
        if ov.green is not None:
            self.green[j] = ov.green
        if ov.yellow is not None:
            self.yellow[j] = ov.yellow
        if ov.all_red is not None:
            self.all_red[j] = ov.all_red
        self.hold[j] = ov.hold
        if ov.start is not None:
            self.set_state(li, ov.start, elapsed=ov.elapsed, now=0.0)

    def set_state(self, light: int | str, state: str, *, elapsed: float = 0.0, now: float = 0.0) -> None:
        """Shift a light's junction cycle so that at ``now`` its group is ``elapsed`` s into ``state``."""
        li = self.ids.index(light) if isinstance(light, str) else int(light)
        j = int(self.junction_index[li])
        k = int(self.group[li])
        period = self._period(j)
        starts = {"green": k * period, "yellow": k * period + self.green[j]}
        starts["red"] = ((k + 1) % self.group_count[j]) * period
        if state not in starts:
            raise ValueError(f"light state must be green, yellow or red, not {state!r}")
        cycle = self.group_count[j] * period
        self.offset[j] = (starts[state] + elapsed - (0.0 if self.hold[j] else now)) % cycle
        self.update(now)

    def update(self, t: float) -> np.ndarray:
        """Recompute every light's state at sim time ``t`` (vectorised); returns the state array."""
        j = self.junction_index
        if len(j) == 0:
            return self.state
        period = self.green + self.yellow + self.all_red
        cycle = self.group_count * period
        tt = np.where(self.hold, 0.0, t) + self.offset
        tau = (tt[j] - self.group * period[j]) % cycle[j]
        self.state = np.where(
            tau < self.green[j], GREEN, np.where(tau < self.green[j] + self.yellow[j], YELLOW, RED)
        ).astype(np.int8)
        return self.state

    def lane_state(self, lanes: np.ndarray) -> np.ndarray:
        """Light state governing each lane index (OFF where no light governs it)."""
        li = self.light_of_lane[lanes]
        if len(self.state) == 0:
            return np.full(len(lanes), OFF, dtype=np.int8)
        return np.where(li >= 0, self.state[np.maximum(li, 0)], OFF).astype(np.int8)

    def messages(self) -> list[TrafficLight]:
        """Every light as the wire's TrafficLight (state, signal pose, stop-line points, lanes)."""
        return [
            TrafficLight(
                id=sig.id,
                state=STATE_NAMES[int(self.state[li])],  # type: ignore[arg-type]
                x=float(sig.x),
                y=float(sig.y),
                stop_x=self.stop_x[li],
                stop_y=self.stop_y[li],
                lanes=self.lane_names[li],
            )
            for li, sig in enumerate(self.signals)
        ]
