"""One scenario run without the bus: the world, its Leaderboard scorer, and the session's messages.

`SimRun` is what the simulator service publishes and consumes, as plain calls: the Tick, the
GroundTruth, the Route and the map text out; an AgentCommand in per tick. `run_in_process` closes
the loop with an in-process agent (the planner pipeline + the planner core, or the baseline lane
follower), for tests and quick evaluations; the service (`service.py`) runs the same loop over Zenoh.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

from paas.maps.geodesy import GeoReference
from paas.maps.towns import town_path
from schemas.session import AgentCommand, GroundTruth, Metrics, Route, Tick
from services.simulator.scoring.keeper import ScoreKeeper
from services.simulator.sensors.navigation import NavigationSensors
from services.simulator.world.scenario import Scenario
from services.simulator.world.world import DT, World


class SimRun:
    """A scenario with one seed: step it with agent commands, read its messages and its score."""

    def __init__(self, scenario: Scenario, seed: int | None = None, session: str = "local") -> None:
        self.scenario = scenario
        self.seed = scenario.seed if seed is None else int(seed)
        self.session = session
        self.world = World(scenario, seed=self.seed, session=session)
        self.route: Route = self.world.route_message(session)
        self.keeper = ScoreKeeper(
            self.route,
            self.world.roadmap,
            scenario=scenario.name,
            seed=self.seed,
            session=session,
            timeout_s=scenario.timeout,
        )
        self._gt = self.world.ground_truth(session)
        self.keeper.update(self._gt)
        self._unscored: list[GroundTruth] = []  # frames advanced to with defer_score, oldest first
        nav = dataclasses.replace(scenario.navigation, rear_to_centre=self.world.vehicle_params.rear_to_centre)
        self.sensors = NavigationSensors(
            nav, GeoReference.of(self.world.roadmap), seed=self.seed, session=session, dt=DT
        )
        self._nav = self._sample_navigation()

    def _sample_navigation(self) -> list:
        e = self._gt.ego
        return self.sensors.sample(self.world.tick, self.world.time, e.x, e.y, e.yaw, e.v)

    def navigation(self) -> list:
        """The GNSS / speedometer / IMU messages measured at the current tick (publishing order, IMU last)."""
        return self._nav

    @property
    def tick_index(self) -> int:
        return self.world.tick

    @property
    def finished(self) -> bool:
        """The route ended (completed, deviated, blocked or timed out)."""
        return self.keeper.finished

    def tick(self, lockstep: bool = True) -> Tick:
        """The clock message of the current tick."""
        return Tick(
            session=self.session,
            tick=self.world.tick,
            stamp=self.world.time,
            dt=DT,
            state="finished" if self.finished else "running",
            lockstep=lockstep,
        )

    def ground_truth(self) -> GroundTruth:
        """The world at the current tick."""
        return self._gt

    def map_text(self) -> str:
        """The OpenDRIVE text of the scenario's town (what the map queryable serves)."""
        return town_path(self.scenario.town).read_text()

    def advance(self, command: AgentCommand | None, *, late: bool = False, defer_score: bool = False) -> GroundTruth:
        """Simulate one tick following `command` (None: keep the last one); score the new frame.

        `defer_score=True` leaves the scoring of the new frame to `score_pending()`, so a lockstep loop
        can publish the frame first and score it while the agent works on it, or later still (the same
        scores: the keeper sees the same frames in the same order, however many wait; `finished` and
        `metrics()` lag until then)."""
        if late:
            self.keeper.record_late_tick()
        self.world.step(DT, command)
        self._gt = self.world.ground_truth(self.session)
        self._nav = self._sample_navigation()
        if defer_score:
            self._unscored.append(self._gt)
        else:
            self.score_pending()
            self.keeper.update(self._gt)
        return self._gt

    def prestep(self) -> None:
        """Advance everything but the ego towards the next tick now (World.prestep): `advance` then only
        moves the ego. For a lockstep loop waiting for the agent; call it after the frame is published and
        scored (both read the world as it is)."""
        self.world.prestep(DT)

    def score_pending(self) -> None:
        """Score, in order, the frames `advance(defer_score=True)` left unscored (else nothing)."""
        pending, self._unscored = self._unscored, []
        for gt in pending:
            self.keeper.update(gt)

    def metrics(self) -> Metrics:
        """Running (or, once finished, final) scores (of every frame so far: a deferred one is scored first)."""
        self.score_pending()
        return self.keeper.metrics()

    def perception_sensors(self, *, lidar: bool = True, camera: bool = True) -> list[tuple[int, Callable[[], object]]]:
        """(every k ticks, make the message) of the LiDAR (LidarSweep) and the front camera (CameraImage).

        Call a maker at ticks k with `tick_index % every == 0`, after `advance`: it senses the world there."""
        out: list[tuple[int, Callable[[], object]]] = []
        sid, world = self.session, self.world
        if lidar:
            from services.simulator.sensors.lidar import Lidar, LidarConfig
            from services.simulator.world.buildings import statics_for

            sensor = Lidar(LidarConfig(), statics_for(world.roadmap), seed=self.seed)
            out.append(
                (
                    max(1, round(sensor.config.period / DT)),
                    lambda: sensor.sweep_message(
                        sensor.scan_world(world), session=sid, tick=world.tick, stamp_end=world.time
                    ),
                )
            )
        if camera:
            from services.simulator.sensors.camera import camera_for

            cam = camera_for(world)
            out.append(
                (
                    max(1, round(cam.config.period / DT)),
                    lambda: cam.image_message(cam.render_world(world), session=sid, tick=world.tick, stamp=world.time),
                )
            )
        return out


class InProcessLocalization:
    """The localization core fed with a run's navigation sensors: `localize` of PipelineAgent, in process.

    Called once per frame: pushes the tick's GNSS / speedometer / IMU messages and returns the estimate."""

    def __init__(self, run: SimRun, config=None) -> None:
        from services.localization.core import Localizer

        self.run = run
        self.localizer = Localizer(GeoReference.of(run.world.roadmap), config, session=run.session)
        self.estimates: list = []

    def __call__(self, _gt: GroundTruth):
        est = self.localizer.push_all(self.run.navigation())
        if est is not None:
            self.estimates.append((est, self.run.ground_truth().ego))
        return est


class InProcessPerception:
    """The perception cores fed with a run's LiDAR and camera: `perceive` of PipelineAgent, in process.

    Called once per frame with the frame the agent sees (its ego already the localization estimate when
    localization runs): at sensor ticks it senses the world (the simulator's side: LiDAR sweep, JPEG
    camera image, exactly the messages the service publishes), runs the detector + tracker and the
    traffic-light recogniser with the agent's ego pose, and returns the frame rebuilt from their outputs
    (:func:`services.perception.world_view.perceived_frame`). `timing` collects (stage, seconds)."""

    def __init__(self, run: SimRun, *, lidar: bool = True, camera: bool = True, detector=None) -> None:
        from services.perception.lights.recognizer import LightRecognizer
        from services.perception.pipeline import Perception

        self.run = run
        self.sensors = run.perception_sensors(lidar=lidar, camera=camera)
        self.core = Perception(detector)
        self.lights = LightRecognizer(run.world.roadmap, run.route) if camera else None
        self.tracks = None
        self.observations = None
        self.timing: dict[str, list[float]] = {"sense": [], "tracks": [], "lights": []}

    def __call__(self, frame: GroundTruth) -> GroundTruth:
        from schemas.perception import LidarSweep
        from services.perception.world_view import perceived_frame

        k = self.run.tick_index
        pose = (frame.ego.x, frame.ego.y, frame.ego.yaw)
        for every, make in self.sensors:
            if k % every:
                continue
            t0 = time.perf_counter()
            msg = make()
            t1 = time.perf_counter()
            self.timing["sense"].append(t1 - t0)
            if isinstance(msg, LidarSweep):
                _, self.tracks = self.core.process(msg, pose)
                self.timing["tracks"].append(time.perf_counter() - t1)
            elif self.lights is not None:
                self.observations = self.lights.observe(msg, pose)
                self.timing["lights"].append(time.perf_counter() - t1)
        return perceived_frame(frame, self.tracks, self.observations)


Agent = Callable[[GroundTruth], AgentCommand | None]
"""An agent maps the tick's ground truth to its command (None: keep following the last one)."""


def run_in_process(run: SimRun, agent: Agent, *, max_ticks: int | None = None) -> Metrics:
    """Lockstep loop with an in-process agent until the route ends; the final Metrics."""
    limit = max_ticks if max_ticks is not None else int(run.scenario.timeout / DT) + 1
    t0 = time.perf_counter()
    while not run.finished and run.tick_index < limit:
        command = agent(run.ground_truth())
        run.advance(command)
    m = run.metrics()
    m.wall_time = time.perf_counter() - t0
    return m
