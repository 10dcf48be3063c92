"""The world as perception sees it: tracked objects and light observations in the shape the agent consumes.

The planner's pipeline and the prediction core read a :class:`~schemas.session.GroundTruth`-shaped frame
(ego, actors, traffic lights). When perception runs, :func:`perceived_frame` rebuilds that frame from
perception's outputs only, keeping from the simulator's frame just its clock (session, tick, stamp) and
the ego (which the caller has already replaced by the localization estimate, when there is one):

* **actors** from :class:`~schemas.perception.TrackedObjects` (confirmed and coasting tracks), moved from
  the sweep's stamp to the frame's stamp at constant velocity and acceleration along the heading (a
  sweep is up to one LiDAR period, 0.1 s, plus the processing latency older than the frame);
  class `unknown` becomes `static` when slower than `STILL_SPEED`, else `vehicle`; a vehicle slower than
  `STANDING_SPEED` stands (its filtered speed is noise);
* **traffic lights** from :class:`~schemas.camera.LightObservations`: only the lights the camera saw
  guarding the ego's lane at the next junction (nothing else is known), each with its stop line and the
  connector lane it guards, so the pipeline stops there exactly as it does for a true light. A light the
  recogniser could not classify (`unknown`: occluded or too small) becomes `yellow`: the planner stops
  for it when it comfortably can, and drives on when it cannot (as for a light turning yellow).

:class:`PerceptionFeed` keeps a session's newest outputs for a bus adapter (thread-safe callbacks) and
answers a frame with the perceived frame or why there is none (missing or stale outputs).
"""

from __future__ import annotations

import math
import threading

import msgspec

from schemas.camera import LightObservations
from schemas.perception import TrackedObjects
from schemas.session import Actor, GroundTruth, TrafficLight

STILL_SPEED = 0.5  # m/s: an `unknown` object slower than this is a static obstacle
STANDING_SPEED = 0.5
"""m/s: a tracked vehicle slower than this stands (v = a = 0). The filter's speed of a parked car jitters
between 0.03 and 0.3 m/s (measured on static_obstacle); the pipeline's parked-car rule needs it at rest."""
LIGHT_STATES = {"red": "red", "yellow": "yellow", "green": "green", "off": "off", "unknown": "yellow"}
"""Observed light class -> the TrafficLight state the pipeline acts on (unknown: stop if comfortable)."""


def actors_from_tracks(tracks: TrackedObjects, stamp: float) -> list[Actor]:
    """The tracks as Actors at sim time `stamp` (constant velocity and acceleration from the sweep's stamp)."""
    dt = max(stamp - tracks.stamp, 0.0)
    out = []
    for t in tracks.objects:
        # speed after dt, never reversing; the distance travelled is that of the clipped profile
        v1 = max(t.v + t.a * dt, 0.0)
        t_move = dt if t.a >= 0.0 or t.v + t.a * dt >= 0.0 else -t.v / t.a
        ds = t.v * t_move + 0.5 * t.a * t_move * t_move
        kind = t.kind
        if kind == "unknown":
            kind = "static" if t.v < STILL_SPEED else "vehicle"
        if kind == "vehicle" and t.v < STANDING_SPEED:
            v1, ds = 0.0, 0.0
        out.append(
            Actor(
                id=t.id,
                kind=kind,  # type: ignore[arg-type]
                x=t.x + ds * math.cos(t.yaw),
                y=t.y + ds * math.sin(t.yaw),
                yaw=t.yaw,
                v=v1,
                a=t.a if v1 > 0.0 else 0.0,  # a standing (or braked-to-rest) object does not accelerate
                length=t.length,
                width=t.width,
                height=t.height,
            )
        )
    return out


def lights_from_observations(lights: LightObservations) -> list[TrafficLight]:
    """The observed lights of the ego's next junction as TrafficLights with their stop line and lane."""
    out = []
    for ob in lights.observations:
        out.append(
            TrafficLight(
                id=ob.signal,
                state=LIGHT_STATES[ob.state],  # type: ignore[arg-type]
                x=ob.stop_map_x,
                y=ob.stop_map_y,
                stop_x=[ob.stop_map_x],
                stop_y=[ob.stop_map_y],
                lanes=[ob.lane] if ob.lane else [],
            )
        )
    return out


def perceived_frame(frame: GroundTruth, tracks: TrackedObjects | None, lights: LightObservations | None) -> GroundTruth:
    """`frame` with its actors and lights replaced by what perception reported (none: nothing seen)."""
    actors = actors_from_tracks(tracks, frame.stamp) if tracks is not None and tracks.status == "ok" else []
    seen = lights_from_observations(lights) if lights is not None and lights.status == "ok" else []
    return msgspec.structs.replace(frame, actors=actors, traffic_lights=seen)


class PerceptionFeed:
    """The newest TrackedObjects and LightObservations of a session, fed from bus callbacks.

    :meth:`frame` gives the perceived frame for a GroundTruth-shaped `frame`, or a string saying why not:
    no tracks (or, with `lights` required, no light observations) yet, or the newest older than `max_age_s`.
    With `wait_s` > 0 (lockstep), when the sensors are due at the frame's stamp (one sensor period, learnt
    from consecutive stamps, after the newest output), it waits up to `wait_s` for the outputs of that stamp.
    """

    def __init__(self, *, max_age_s: float, lights: bool = True) -> None:
        self.max_age_s = max_age_s
        self.need_lights = lights
        self.tracks: TrackedObjects | None = None
        self.lights: LightObservations | None = None
        self._period: dict[str, float] = {}
        self._cond = threading.Condition()
        self.counts = {"tracks": 0, "lights": 0, "errors": 0, "waited_out": 0}

    @property
    def active(self) -> bool:
        """Perception's outputs have arrived."""
        return self.tracks is not None or self.lights is not None

    def _keep(self, name: str, old, new) -> bool:
        if old is not None and new.stamp < old.stamp:
            return False
        if old is not None and new.stamp > old.stamp:
            self._period[name] = new.stamp - old.stamp
        return True

    def on_tracks(self, msg: TrackedObjects) -> None:
        with self._cond:
            self.counts["tracks"] += 1
            if msg.status != "ok":
                self.counts["errors"] += 1
                return
            if self._keep("tracks", self.tracks, msg):
                self.tracks = msg
            self._cond.notify_all()

    def on_lights(self, msg: LightObservations) -> None:
        with self._cond:
            self.counts["lights"] += 1
            if msg.status != "ok":
                self.counts["errors"] += 1
                return
            if self._keep("lights", self.lights, msg):
                self.lights = msg
            self._cond.notify_all()

    def _due(self, stamp: float) -> bool:
        """Some output of `stamp` is expected but not here yet."""
        eps = 1e-6
        for name, msg in (("tracks", self.tracks), ("lights", self.lights if self.need_lights else None)):
            period = self._period.get(name)
            if msg is not None and period and msg.stamp + period <= stamp + eps and msg.stamp < stamp - eps:
                return True
        return False

    def frame(self, frame: GroundTruth, wait_s: float = 0.0) -> GroundTruth | str:
        """The perceived `frame`, or why there is none."""
        with self._cond:
            due = wait_s > 0.0 and self._due(frame.stamp)
            if due and not self._cond.wait_for(lambda: not self._due(frame.stamp), timeout=wait_s):
                self.counts["waited_out"] += 1
            tracks, lights = self.tracks, self.lights
        ages = age(frame.stamp, tracks, lights)
        if tracks is None:
            return "perception: no tracked objects yet"
        if ages["tracks"] > self.max_age_s:
            return f"perception: tracks {ages['tracks']:.2f} s old"
        if self.need_lights:
            if lights is None:
                return "perception: no traffic-light observations yet"
            if ages["lights"] > self.max_age_s:
                return f"perception: light observations {ages['lights']:.2f} s old"
        return perceived_frame(frame, tracks, lights)


def age(frame_stamp: float, tracks: TrackedObjects | None, lights: LightObservations | None) -> dict[str, float]:
    """How old (s) the newest tracks and light observations are at `frame_stamp` (inf when absent)."""
    return {
        "tracks": frame_stamp - tracks.stamp if tracks is not None else math.inf,
        "lights": frame_stamp - lights.stamp if lights is not None else math.inf,
    }
