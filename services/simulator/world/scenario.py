"""Scenario files: YAML in ``scenarios/``, loaded into a typed, validated model.

The file is parsed with ``yaml.compose`` so every value keeps its line; a malformed file, an unknown
key, a missing key, a wrong type or an out-of-range value fails with :class:`ScenarioError` naming
the file, the key path (``actors[2].trigger.ego_within``) and the line.  The loaded
:class:`Scenario` keeps those lines (``Scenario.where(path)``) so that later checks against the map
(a route that does not plan, an actor off its lane) can point at the same place.

Layout (units SI, yaw in radians counter-clockwise from +x; ``yaw_deg`` is accepted instead)::

    name: red_light_queue            # required, [a-z0-9_]+
    description: ...                 # required
    town: Town01                     # required, a CARLA town in shared/maps/carla
    seeds: [1, 2, 3]                 # default [0, 1, 2]
    start: {x: 0, y: 0, yaw: 0, speed: 0}
    goal: {x: 100, y: 0}
    speed_cap: 11.0                  # the ego's desired-speed cap, m/s
    timeout: 60.0                    # s
    traffic: {vehicles: 10, pedestrians: 20, radius: 120, around: {x:, y:},
              crossing_probability: 0.3, speed_cap: 12.0,
              lane_changes: true,        # random NPCs change lanes (MOBIL) on multi-lane roads
              cyclists: 0}               # random cyclists on the driving lanes (default none)
    lights:                          # overrides, each picking one light (signal id or nearest to `at`)
      - {at: {x:, y:}, start: red, elapsed: 0, green: 10, yellow: 3, all_red: 0, hold: false}
    navigation:                      # the ego's GNSS / IMU / speedometer noise (defaults: sensors/navigation.py)
      gnss: {sigma: 1.0, sigma_alt: 1.5, bias: [0, 0], rate: 10, dropouts: [[20, 25]]}   # a tunnel 20..25 s
      imu: {accel_sigma: 0.1, gyro_sigma: 0.01, gyro_bias_walk: 2e-4, compass_sigma_deg: 2, rate: 20}
      speedometer: {sigma: 0.1, scale_error: 0.01, rate: 20}
    actors:
      - {id: lead, type: vehicle, behaviour: hard_brake, route_s: 30, speed: 9,
         trigger: {time: 6}, decel: 7, hold: 3}
      - {id: kid, type: pedestrian, behaviour: cross, hidden_behind: van,
         trigger: {ego_within: 18}, speed: 1.5}
      - {id: bike, type: cyclist, route_s: 25, speed: 5.0, route: ego}

Vehicles are placed with ``at`` (a pose snapped to the nearest lane of that heading) or ``route_s``
(that far along the ego's route), plus ``offset`` (m to the left of the lane centre).  Vehicle
behaviours: drive, parked, red_light_runner, hard_brake, cut_in; ``route``: random (default), ego, or
a goal point.  Pedestrian behaviours: walk (on the sidewalk at ``at``) and cross (from ``at`` or from
behind the ``hidden_behind`` parked vehicle, to ``to`` or straight across the road).  Triggers:
``time`` (s) or ``ego_within`` (m of ``point``, default the actor itself, wherever it is).
Waiting vehicles (``wait: true``, the default for a triggered red_light_runner) stand still until
their trigger, then set off at ``initial_speed``.  Cyclists (``type: cyclist``) are vehicles with a
bicycle's box (1.8 x 0.6 x 1.7 m by default) and behaviours drive or hard_brake; ``speed`` is their
desired speed (default 5 m/s); without ``offset`` they ride in the right part of the lane.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from services.simulator.sensors.navigation import GnssSpec, ImuSpec, NavigationSpec, SpeedometerSpec
from services.simulator.world.lights import LightOverride
from services.simulator.world.traffic import CYCLIST_SIZE

SCENARIO_DIR = Path(__file__).resolve().parents[3] / "scenarios"
VEHICLE_BEHAVIOURS = ("drive", "parked", "red_light_runner", "hard_brake", "cut_in")
CYCLIST_BEHAVIOURS = ("drive", "hard_brake")
CYCLIST_SPEED = 5.0  # default desired speed of a scripted cyclist, m/s
PEDESTRIAN_BEHAVIOURS = ("walk", "cross")
_NAME = re.compile(r"^[a-z0-9_]+$")
_MISSING = object()


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file, the key path and the line."""


@dataclass(frozen=True)
class Point:
    """A map-frame point, m."""

    x: float
    y: float


@dataclass(frozen=True)
class Pose:
    """A map-frame pose: box centre and yaw (rad)."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Trigger:
    """When a scripted action starts: at sim ``time``, or when the ego comes within ``ego_within`` m of
    ``point`` (default: of the actor itself)."""

    time: float | None = None
    ego_within: float | None = None
    point: Point | None = None


@dataclass(frozen=True)
class VehicleActor:
    """A scripted vehicle (see module doc)."""

    id: str
    behaviour: str = "drive"
    at: Pose | None = None
    route_s: float | None = None
    offset: float = 0.0
    speed: float | None = None
    initial_speed: float | None = None
    route: str | Point = "random"
    length: float = 4.5
    width: float = 1.8
    wait: bool = False
    trigger: Trigger | None = None
    decel: float = 6.0
    hold: float = 2.0
    side: str = "left"
    duration: float = 2.5
    door: bool = False
    key: str = ""
    kind: str = "vehicle"  # or "cyclist"
    height: float = 1.5
    keep_right: bool = False  # a cyclist without an explicit offset rides in the right part of the lane


@dataclass(frozen=True)
class PedestrianActor:
    """A scripted pedestrian (see module doc)."""

    id: str
    behaviour: str = "walk"
    at: Point | None = None
    yaw: float | None = None
    to: Point | None = None
    hidden_behind: str | None = None
    speed: float = 1.3
    trigger: Trigger | None = None
    then: str = "walk"
    key: str = ""


@dataclass(frozen=True)
class TrafficSpec:
    """Random traffic: how many NPC vehicles/pedestrians, where, and how they behave."""

    vehicles: int = 0
    pedestrians: int = 0
    radius: float = 120.0
    around: Point | None = None
    crossing_probability: float = 0.3
    speed_cap: float | None = None
    lane_changes: bool = True  # random NPCs change lanes (MOBIL) where a road has same-direction lanes
    cyclists: int = 0  # random cyclists on the driving lanes


@dataclass(frozen=True)
class Scenario:
    """One scenario file, validated (see module doc)."""

    name: str
    description: str
    town: str
    start: Pose
    goal: Point
    seeds: tuple[int, ...] = (0, 1, 2)
    start_speed: float = 0.0
    goal_yaw: float | None = None
    speed_cap: float = 11.0
    timeout: float = 120.0
    traffic: TrafficSpec = field(default_factory=TrafficSpec)
    lights: tuple[LightOverride, ...] = ()
    vehicles: tuple[VehicleActor, ...] = ()
    pedestrians: tuple[PedestrianActor, ...] = ()
    navigation: NavigationSpec = field(default_factory=NavigationSpec)
    source: str = "<string>"
    lines: dict[str, int] = field(default_factory=dict, compare=False, repr=False)

    @property
    def seed(self) -> int:
        """The first (default) seed."""
        return self.seeds[0]

    def where(self, path: str) -> str:
        """``file:line: path`` of a key (the nearest enclosing key that has a line)."""
        probe = path
        while probe and probe not in self.lines:
            probe = probe.rsplit(".", 1)[0] if "." in probe else ""
        line = self.lines.get(probe, 1)
        return f"{self.source}:{line}: {path}"

    def error(self, path: str, message: str) -> ScenarioError:
        """A ScenarioError pointing at ``path``."""
        return ScenarioError(f"{self.where(path)}: {message}")


# --- the reader ---------------------------------------------------------------------------------


class _Reader:
    """Typed access to one YAML mapping node; records every key's line and rejects unknown keys."""

    def __init__(self, node: yaml.Node, path: str, ctx: _Context) -> None:
        self.node, self.path, self.ctx = node, path, ctx
        if not isinstance(node, yaml.MappingNode):
            raise ctx.error(node, path, f"expected a mapping, got {_kind(node)}")
        self.items: dict[str, tuple[yaml.Node, yaml.Node]] = {}
        for k, v in node.value:
            if not isinstance(k, yaml.ScalarNode):
                raise ctx.error(k, path, "keys must be plain strings")
            if k.value in self.items:
                raise ctx.error(k, self._sub(k.value), "duplicate key")
            self.items[k.value] = (k, v)
            ctx.lines[self._sub(k.value)] = k.start_mark.line + 1
        self.used: set[str] = set()

    def _sub(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.items

    def node_of(self, key: str) -> yaml.Node:
        return self.items[key][1]

    def value(self, key: str, kind: str, default: Any = _MISSING, *, check=None, allowed=None) -> Any:
        """The value at ``key`` converted to ``kind`` (float, int, bool, str), validated."""
        self.used.add(key)
        path = self._sub(key)
        if key not in self.items:
            if default is _MISSING:
                raise self.ctx.error(self.node, path, "required key is missing")
            return default
        node = self.items[key][1]
        val = self.ctx.scalar(node, path, kind)
        if allowed is not None and val not in allowed:
            raise self.ctx.error(node, path, f"must be one of {', '.join(map(str, allowed))}, not {val!r}")
        if check is not None:
            problem = check(val)
            if problem:
                raise self.ctx.error(node, path, problem)
        return val

    def mapping(self, key: str, required: bool = False) -> _Reader | None:
        self.used.add(key)
        if key not in self.items:
            if required:
                raise self.ctx.error(self.node, self._sub(key), "required key is missing")
            return None
        return _Reader(self.items[key][1], self._sub(key), self.ctx)

    def sequence(self, key: str) -> list[tuple[yaml.Node, str]]:
        self.used.add(key)
        if key not in self.items:
            return []
        node = self.items[key][1]
        if isinstance(node, yaml.ScalarNode) and node.tag.endswith(":null"):
            return []
        if not isinstance(node, yaml.SequenceNode):
            raise self.ctx.error(node, self._sub(key), f"expected a list, got {_kind(node)}")
        return [(item, f"{self._sub(key)}[{i}]") for i, item in enumerate(node.value)]

    def finish(self) -> None:
        extra = [k for k in self.items if k not in self.used]
        if extra:
            k = extra[0]
            allowed = ", ".join(sorted(self.used))
            raise self.ctx.error(self.items[k][0], self._sub(k), f"unknown key (allowed here: {allowed})")


def _kind(node: yaml.Node) -> str:
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    if isinstance(node, yaml.SequenceNode):
        return "a list"
    return f"the scalar {node.value!r}"


class _Context:
    def __init__(self, source: str) -> None:
        self.source = source
        self.lines: dict[str, int] = {}
        self.constructor = yaml.constructor.SafeConstructor()

    def error(self, node: yaml.Node, path: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source}:{node.start_mark.line + 1}: {path}: {message}")

    def scalar(self, node: yaml.Node, path: str, kind: str) -> Any:
        if not isinstance(node, yaml.ScalarNode):
            raise self.error(node, path, f"expected a {kind}, got {_kind(node)}")
        try:
            val = self.constructor.construct_object(node)
        except yaml.YAMLError as exc:
            raise self.error(node, path, f"bad value: {exc}") from None
        if kind == "float":
            if isinstance(val, bool) or not isinstance(val, int | float):
                raise self.error(node, path, f"expected a number, got {node.value!r}")
            if not math.isfinite(val):
                raise self.error(node, path, "must be finite")
            return float(val)
        if kind == "int":
            if isinstance(val, bool) or not isinstance(val, int):
                raise self.error(node, path, f"expected an integer, got {node.value!r}")
            return val
        if kind == "bool":
            if not isinstance(val, bool):
                raise self.error(node, path, f"expected true or false, got {node.value!r}")
            return val
        if not isinstance(val, str) or not val.strip():
            raise self.error(node, path, f"expected a non-empty string, got {node.value!r}")
        return val


def _positive(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _non_negative(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


def _probability(v: float) -> str | None:
    return None if 0.0 <= v <= 1.0 else "must be within 0..1"


def _point(r: _Reader) -> Point:
    p = Point(r.value("x", "float"), r.value("y", "float"))
    r.finish()
    return p


def _pose(r: _Reader, *, speed: bool = False) -> tuple[Pose, float]:
    x, y = r.value("x", "float"), r.value("y", "float")
    if r.has("yaw") and r.has("yaw_deg"):
        raise r.ctx.error(r.node_of("yaw_deg"), r._sub("yaw_deg"), "give yaw or yaw_deg, not both")
    yaw = math.radians(r.value("yaw_deg", "float")) if r.has("yaw_deg") else r.value("yaw", "float")
    r.used.update({"yaw", "yaw_deg"})
    v = r.value("speed", "float", 0.0, check=_non_negative) if speed else 0.0
    r.finish()
    return Pose(x, y, yaw), v


def _trigger(r: _Reader | None) -> Trigger | None:
    if r is None:
        return None
    t = r.value("time", "float", None, check=_non_negative)
    d = r.value("ego_within", "float", None, check=_positive)
    pr = r.mapping("point")
    point = _point(pr) if pr else None
    if (t is None) == (d is None):
        raise r.ctx.error(r.node, r.path, "a trigger needs exactly one of time, ego_within")
    if point is not None and d is None:
        raise r.ctx.error(r.node, r.path + ".point", "point only goes with ego_within")
    r.finish()
    return Trigger(time=t, ego_within=d, point=point)


def _vehicle(r: _Reader, actor_id: str, kind: str = "vehicle") -> VehicleActor:
    bike = kind == "cyclist"
    behaviour = r.value("behaviour", "str", "drive", allowed=CYCLIST_BEHAVIOURS if bike else VEHICLE_BEHAVIOURS)
    at_r = r.mapping("at")
    at = _pose(at_r)[0] if at_r else None
    route_s = r.value("route_s", "float", None, check=_non_negative)
    if (at is None) == (route_s is None):
        raise r.ctx.error(r.node, r.path, "a vehicle needs exactly one of at, route_s")
    route: str | Point = "random"
    if r.has("route"):
        node = r.node_of("route")
        if isinstance(node, yaml.MappingNode):
            route = _point(_Reader(node, r._sub("route"), r.ctx))
            r.used.add("route")
        else:
            route = r.value("route", "str", allowed=("random", "ego"))
    trigger = _trigger(r.mapping("trigger"))
    if behaviour in ("hard_brake", "cut_in") and trigger is None:
        raise r.ctx.error(r.node, r.path + ".trigger", f"behaviour {behaviour} needs a trigger")
    wait = r.value("wait", "bool", behaviour == "red_light_runner" and trigger is not None)
    if wait and trigger is None:
        raise r.ctx.error(r.node, r.path + ".wait", "a waiting vehicle needs a trigger")
    actor = VehicleActor(
        id=actor_id,
        behaviour=behaviour,
        at=at,
        route_s=route_s,
        offset=r.value("offset", "float", 0.0),
        speed=r.value("speed", "float", CYCLIST_SPEED if bike else None, check=_non_negative),
        initial_speed=r.value("initial_speed", "float", None, check=_non_negative),
        route=route,
        length=r.value("length", "float", CYCLIST_SIZE[0] if bike else 4.5, check=_positive),
        width=r.value("width", "float", CYCLIST_SIZE[1] if bike else 1.8, check=_positive),
        height=r.value("height", "float", CYCLIST_SIZE[2] if bike else 1.5, check=_positive),
        kind=kind,
        keep_right=bike and not r.has("offset"),
        wait=wait,
        trigger=trigger,
        decel=r.value("decel", "float", 6.0, check=_positive),
        hold=r.value("hold", "float", 2.0, check=_non_negative),
        side=r.value("side", "str", "left", allowed=("left", "right")),
        duration=r.value("duration", "float", 2.5, check=_positive),
        door=r.value("door", "bool", False),
        key=r.path,
    )
    if actor.door and behaviour != "parked":
        raise r.ctx.error(r.node_of("door"), r._sub("door"), "only parked vehicles have a door")
    r.finish()
    return actor


def _pedestrian(r: _Reader, actor_id: str) -> PedestrianActor:
    behaviour = r.value("behaviour", "str", "walk", allowed=PEDESTRIAN_BEHAVIOURS)
    at_r = r.mapping("at")
    at = _point(at_r) if at_r else None
    to_r = r.mapping("to")
    to = _point(to_r) if to_r else None
    hidden = r.value("hidden_behind", "str", None)
    if (at is None) == (hidden is None):
        raise r.ctx.error(r.node, r.path, "a pedestrian needs exactly one of at, hidden_behind")
    if behaviour == "walk" and (to is not None or hidden is not None):
        raise r.ctx.error(r.node, r.path, "a walking pedestrian takes only at (and yaw)")
    yaw = r.value("yaw", "float", None)
    trigger = _trigger(r.mapping("trigger"))
    actor = PedestrianActor(
        id=actor_id,
        behaviour=behaviour,
        at=at,
        yaw=yaw,
        to=to,
        hidden_behind=hidden,
        speed=r.value("speed", "float", 1.3, check=_positive),
        trigger=trigger,
        then=r.value("then", "str", "walk", allowed=("walk", "stand")),
        key=r.path,
    )
    r.finish()
    return actor


def _light(r: _Reader) -> LightOverride:
    signal = r.value("signal", "str", None)
    at_r = r.mapping("at")
    at = _point(at_r) if at_r else None
    if (signal is None) == (at is None):
        raise r.ctx.error(r.node, r.path, "a light override needs exactly one of signal, at")
    ov = LightOverride(
        signal=signal,
        at=(at.x, at.y) if at else None,
        green=r.value("green", "float", None, check=_positive),
        yellow=r.value("yellow", "float", None, check=_non_negative),
        all_red=r.value("all_red", "float", None, check=_non_negative),
        start=r.value("start", "str", None, allowed=("green", "yellow", "red")),
        elapsed=r.value("elapsed", "float", 0.0, check=_non_negative),
        hold=r.value("hold", "bool", False),
    )
    r.finish()
    return ov


def _traffic(r: _Reader | None) -> TrafficSpec:
    if r is None:
        return TrafficSpec()
    around_r = r.mapping("around")
    spec = TrafficSpec(
        vehicles=r.value("vehicles", "int", 0, check=lambda v: None if 0 <= v <= 500 else "must be within 0..500"),
        pedestrians=r.value(
            "pedestrians", "int", 0, check=lambda v: None if 0 <= v <= 500 else "must be within 0..500"
        ),
        radius=r.value("radius", "float", 120.0, check=_positive),
        around=_point(around_r) if around_r else None,
        crossing_probability=r.value("crossing_probability", "float", 0.3, check=_probability),
        speed_cap=r.value("speed_cap", "float", None, check=_positive),
        lane_changes=r.value("lane_changes", "bool", True),
        cyclists=r.value("cyclists", "int", 0, check=lambda v: None if 0 <= v <= 500 else "must be within 0..500"),
    )
    r.finish()
    return spec


def _navigation(r: _Reader | None) -> NavigationSpec:
    """The `navigation:` section: sensor noise, rates and GNSS dropouts (everything optional)."""
    d = NavigationSpec()
    if r is None:
        return d
    g, i, sp = d.gnss, d.imu, d.speedometer
    gr, ir, sr = r.mapping("gnss"), r.mapping("imu"), r.mapping("speedometer")
    if gr is not None:
        bias = [gr.ctx.scalar(n, p, "float") for n, p in gr.sequence("bias")] or list(g.bias_m)
        if len(bias) != 2:
            raise gr.ctx.error(gr.node_of("bias"), "navigation.gnss.bias", "needs [east, north] in m")
        windows = []
        for node, path in gr.sequence("dropouts"):
            if not isinstance(node, yaml.SequenceNode):
                raise gr.ctx.error(node, path, f"expected [t0, t1], got {_kind(node)}")
            w = [gr.ctx.scalar(n, f"{path}[{j}]", "float") for j, n in enumerate(node.value)]
            if len(w) != 2 or not 0.0 <= w[0] < w[1]:
                raise gr.ctx.error(node, path, "a dropout is [t0, t1] with 0 <= t0 < t1, s")
            windows.append((w[0], w[1]))
        g = GnssSpec(
            rate_hz=gr.value("rate", "float", g.rate_hz, check=_positive),
            sigma_m=gr.value("sigma", "float", g.sigma_m, check=_non_negative),
            sigma_alt_m=gr.value("sigma_alt", "float", g.sigma_alt_m, check=_non_negative),
            bias_m=(bias[0], bias[1]),
            dropouts=tuple(windows),
        )
        gr.finish()
    if ir is not None:
        i = ImuSpec(
            rate_hz=ir.value("rate", "float", i.rate_hz, check=_positive),
            accel_sigma=ir.value("accel_sigma", "float", i.accel_sigma, check=_non_negative),
            gyro_sigma=ir.value("gyro_sigma", "float", i.gyro_sigma, check=_non_negative),
            gyro_bias_walk=ir.value("gyro_bias_walk", "float", i.gyro_bias_walk, check=_non_negative),
            gyro_bias_sigma0=ir.value("gyro_bias_sigma0", "float", i.gyro_bias_sigma0, check=_non_negative),
            compass_sigma_deg=ir.value("compass_sigma_deg", "float", i.compass_sigma_deg, check=_non_negative),
        )
        ir.finish()
    if sr is not None:
        sp = SpeedometerSpec(
            rate_hz=sr.value("rate", "float", sp.rate_hz, check=_positive),
            sigma=sr.value("sigma", "float", sp.sigma, check=_non_negative),
            scale_error=sr.value("scale_error", "float", sp.scale_error),
        )
        sr.finish()
    r.finish()
    return NavigationSpec(gnss=g, imu=i, speedometer=sp)


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parse and validate a scenario document (``source`` names it in error messages)."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 1
        raise ScenarioError(f"{source}:{line}: YAML syntax error: {exc.problem or exc}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{source}:1: YAML error: {exc}") from None
    ctx = _Context(source)
    if root is None:
        raise ScenarioError(f"{source}:1: the file is empty")
    r = _Reader(root, "", ctx)
    name = r.value("name", "str", check=lambda v: None if _NAME.match(v) else "use lower-case letters, digits and _")
    description = r.value("description", "str")
    town = r.value(
        "town", "str", check=lambda v: None if re.match(r"^[A-Za-z0-9_]+$", v) else "a town name like Town01"
    )
    seeds_items = r.sequence("seeds")
    seeds = tuple(ctx.scalar(node, path, "int") for node, path in seeds_items) if r.has("seeds") else (0, 1, 2)
    if not seeds:
        raise ctx.error(r.node_of("seeds"), "seeds", "needs at least one seed")
    if len(set(seeds)) != len(seeds):
        raise ctx.error(r.node_of("seeds"), "seeds", "seeds must be distinct")
    start, start_speed = _pose(r.mapping("start", required=True), speed=True)  # type: ignore[arg-type]
    goal_r = r.mapping("goal", required=True)
    assert goal_r is not None
    goal = Point(goal_r.value("x", "float"), goal_r.value("y", "float"))
    goal_yaw = goal_r.value("yaw", "float", None)
    goal_r.finish()
    speed_cap = r.value("speed_cap", "float", 11.0, check=_positive)
    timeout = r.value("timeout", "float", 120.0, check=_positive)
    traffic = _traffic(r.mapping("traffic"))
    navigation = _navigation(r.mapping("navigation"))
    lights = tuple(_light(_Reader(node, path, ctx)) for node, path in r.sequence("lights"))
    vehicles: list[VehicleActor] = []
    pedestrians: list[PedestrianActor] = []
    ids: set[str] = set()
    for node, path in r.sequence("actors"):
        ar = _Reader(node, path, ctx)
        actor_id = ar.value("id", "str")
        if actor_id in ids:
            raise ctx.error(ar.node_of("id"), path + ".id", f"duplicate actor id {actor_id!r}")
        ids.add(actor_id)
        kind = ar.value("type", "str", allowed=("vehicle", "cyclist", "pedestrian"))
        if kind in ("vehicle", "cyclist"):
            vehicles.append(_vehicle(ar, actor_id, kind))
        else:
            pedestrians.append(_pedestrian(ar, actor_id))
    parked = {v.id for v in vehicles if v.behaviour == "parked"}
    for p in pedestrians:
        if p.hidden_behind is not None and p.hidden_behind not in parked:
            raise ctx.error(
                root, p.key + ".hidden_behind", f"{p.hidden_behind!r} is not a parked vehicle of this scenario"
            )
    r.finish()
    for p in pedestrians:
        if p.hidden_behind is not None:
            ctx.lines.setdefault(p.key + ".hidden_behind", ctx.lines.get(p.key + ".id", 1))
    return Scenario(
        name=name,
        description=description,
        town=town,
        start=start,
        goal=goal,
        seeds=seeds,
        start_speed=start_speed,
        goal_yaw=goal_yaw,
        speed_cap=speed_cap,
        timeout=timeout,
        traffic=traffic,
        lights=lights,
        vehicles=tuple(vehicles),
        pedestrians=tuple(pedestrians),
        navigation=navigation,
        source=source,
        lines=dict(ctx.lines),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate one scenario file (a name like ``stop_sign`` is looked up in ``scenarios/``)."""
    p = Path(path)
    if not p.suffix and not p.exists():
        p = SCENARIO_DIR / f"{p.name}.yaml"
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{p}:1: cannot read the scenario file: {exc.strerror or exc}") from None
    return parse_scenario(text, str(p))


def scenario_files(folder: str | Path = SCENARIO_DIR) -> list[Path]:
    """The scenario files of a folder, sorted by name."""
    return sorted(Path(folder).glob("*.yaml"))


def load_scenarios(folder: str | Path = SCENARIO_DIR) -> list[Scenario]:
    """Every scenario of a folder, validated, sorted by file name."""
    return [load_scenario(p) for p in scenario_files(folder)]
