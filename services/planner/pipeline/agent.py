"""The agent of one session frame by frame: world -> plan request -> planner -> AgentCommand.

Bus-free, so the Zenoh adapter (`service.py`) and in-process closed loops (tests, quick evaluations)
share it; `plan` is any callable from PlanRequest to PlanReply — `PlannerClient.plan` over Zenoh, or
`Planner.plan` in-process; `predict` (optional) gives map-based hypotheses per actor id and the
time they are valid from, used (when fresh) instead of the planner's constant-velocity assumption. It never stays silent: stale inputs, the ego off the route, a core
failure, a planner exception or an error reply all become a braking fallback command.

`localize` (optional; called once per frame) gives the localization filter's newest EgoEstimate:
when set, the ego state comes from the estimate, never from `GroundTruth.ego` (the frame's actors
come from `perceive` when set, else from the frame). While there is no estimate, it is not converged or older than
`max_input_age_s`, the agent holds the ego still (an empty trajectory: brake and hold the wheel; counted
`localizing`).

`perceive` (optional; called once per frame, after `localize`) gives the frame as perception sees it
(:func:`services.perception.world_view.perceived_frame`: actors from tracks, lights from the camera) or a
string saying why there is none (stale or missing outputs: the agent brakes, counted `perception_stale`).

Between replans a frame is answered with the held plan (`_hold`). With `hold_first` (the bus adapter) that
happens before `localize` and `perceive` are asked: there they only wait for and read the newest inputs, which a
held answer does not use, so the frame is answered without waiting for them. In process they feed the filters
and sensors of every frame, so they run first (the default).

With `announce_holds(dt)` (the bus adapter, in lockstep) a freshly planned command says how many of the next
frames (ticks of `dt` seconds) `_hold` will answer with it (`AgentCommand.hold_ticks`), so the simulator steps
them without waiting for answers it already has; their held answers are still made and counted here.

Requests ask for the planner's lazy collision check by default (`collision_check`; the same trajectory as the
full check, fewer candidates checked: planner.py `_collide_lazy`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence

import msgspec

from schemas.navigation import EgoEstimate
from schemas.planner import PlanReply, PlanRequest, Prediction, Trajectory
from schemas.session import AgentCommand, EgoTruth, GroundTruth
from services.planner.pipeline.core import PipelineCore, SafeStop, fallback_command

log = logging.getLogger("paas.pipeline")


STOPPED_V = 0.5  # m/s: below this a trajectory's curvature samples are dyaw/ds with ds -> 0


def _steady_curvature(traj: Trajectory) -> Trajectory:
    """The trajectory with its curvature held from the last sample faster than STOPPED_V.

    Where a plan comes to a stop, its curvature is a ratio of vanishing increments (dyaw/ds): the
    tracking controller reads it to place the rear axle and would steer after noise (seen when the
    plan starts off the lane centre, as it does on an estimated ego pose)."""
    v, kappa = traj.v, traj.kappa
    if len(kappa) != len(v) or not kappa or min(v) >= STOPPED_V:
        return traj
    fast = [i for i, vi in enumerate(v) if vi >= STOPPED_V]
    out = list(kappa)
    hold = kappa[fast[-1]] if fast else 0.0
    for i in range((fast[-1] + 1) if fast else 0, len(out)):
        out[i] = hold
    return msgspec.structs.replace(traj, kappa=out)


class PipelineAgent:
    """Turns frames into commands with `core` and `plan`; `counts` says what happened how often."""

    def __init__(
        self,
        core: PipelineCore,
        plan: Callable[[PlanRequest], PlanReply],
        *,
        fallback_decel: float = 4.0,
        on_request: Callable[[PlanRequest], None] | None = None,
        on_reply: Callable[[PlanReply], None] | None = None,
        predict: Callable[[GroundTruth], tuple[Mapping[str, Sequence[Prediction]], float] | None] | None = None,
        localize: Callable[[GroundTruth], EgoEstimate | None] | None = None,
        perceive: Callable[[GroundTruth], GroundTruth | str] | None = None,
        collision_check: str = "lazy",
        hold_first: bool = False,
    ) -> None:
        self.core, self.plan, self.fallback_decel = core, plan, fallback_decel
        self.collision_check = collision_check  # options.collision_check of every request (lazy: same plan, less work)
        self.predict = predict
        self.hold_first = hold_first
        self.localize = localize
        self.perceive = perceive
        self.on_request, self.on_reply = on_request, on_reply
        self.counts = {"frames": 0, "planned": 0, "held": 0, "fallback": 0, "safe_stop": 0, "errors": 0}
        self.counts["localizing"] = 0
        self.counts["perception_stale"] = 0
        self._last: AgentCommand | None = None
        self._estimate: EgoEstimate | None = None
        self._hold_ticks = 0  # announced on fresh plans (announce_holds)

    def __call__(self, gt: GroundTruth, now: float | None = None) -> AgentCommand:
        """The command answering frame `gt` (`now`: the sim clock, for freshness)."""
        self.counts["frames"] += 1
        if self.hold_first:
            held = self._hold(gt, now)
            if held is not None:
                return held
        if self.localize is not None:
            gt, waiting = self._localized(gt)
            if waiting:
                # no trustworthy pose: no geometry either. An empty trajectory makes the vehicle's
                # controller brake to a standstill holding the wheel (a plan drawn from a bad pose would
                # make it swerve towards the wrong place).
                self.counts["localizing"] += 1
                self._last = None
                empty = Trajectory(t=[], x=[], y=[], yaw=[], v=[], a=[], kappa=[])
                return AgentCommand(
                    session=self.core.session or gt.session,
                    tick=gt.tick,
                    stamp=gt.stamp,
                    trajectory=empty,
                    status="fallback",
                    source="pipeline",
                    note=waiting,
                )
        if self.perceive is not None:
            seen = self.perceive(gt)
            if isinstance(seen, str):  # perception's outputs are missing or stale: nothing to plan around
                self.counts["perception_stale"] += 1
                self._last = None
                return self._brake(gt, seen)
            gt = seen
        held = self._hold(gt, now)
        if held is not None:
            return held
        command = self._plan(gt, now)
        self._last = command if command.status == "ok" else None
        return command

    def announce_holds(self, dt: float | None) -> int:
        """From now on, a fresh plan's command announces the frames `_hold` will answer with it, for frames
        `dt` seconds apart (None: announce nothing); returns that count. Only for a caller whose frames come
        in order and fresh (lockstep): `_hold` refuses stale ones, and an announced hold cannot be taken back."""
        period = self.core.config.replan_period_s
        if dt is None or dt <= 0.0 or period <= 0.0:
            self._hold_ticks = 0
        else:  # frames j = 1, 2, ... after the plan with j dt < period - 1e-6 (the window of `_hold`)
            self._hold_ticks = max(0, math.ceil((period - 1e-6) / dt) - 1)
        return self._hold_ticks

    def _localized(self, gt: GroundTruth) -> tuple[GroundTruth, str]:
        """`gt` with the ego from the newest estimate, and '' ; or (gt, why the ego must wait)."""
        est = self.localize(gt)
        if est is not None and (self._estimate is None or est.stamp >= self._estimate.stamp):
            self._estimate = est
        est = self._estimate
        if est is None:
            return gt, "localization: no estimate yet"
        ego = EgoTruth(
            x=est.x,
            y=est.y,
            yaw=est.yaw,
            v=est.v,
            a=est.a,
            kappa=est.kappa,
            length=gt.ego.length,
            width=gt.ego.width,
        )
        gt = msgspec.structs.replace(gt, ego=ego)
        if not est.converged or est.status == "error":
            return gt, "localization: not converged"
        if gt.stamp - est.stamp > self.core.config.max_input_age_s:
            return gt, f"localization: estimate {gt.stamp - est.stamp:.2f} s old"
        return gt, ""

    def _hold(self, gt: GroundTruth, now: float | None) -> AgentCommand | None:
        """Between replans, the last good plan again for this tick (its own stamp: the ego keeps following it).

        Only for fresh, in-order frames: anything the core would refuse goes through it (and brakes)."""
        last, cfg = self._last, self.core.config
        if (
            last is None
            or cfg.replan_period_s <= 0.0
            or not last.stamp <= gt.stamp < last.stamp + cfg.replan_period_s - 1e-6
        ):
            return None
        if now is not None and now - gt.stamp > cfg.max_input_age_s:
            return None
        self.counts["held"] += 1
        return msgspec.structs.replace(last, tick=gt.tick, note="held until the next replan", hold_ticks=0)

    def _plan(self, gt: GroundTruth, now: float | None) -> AgentCommand:
        core = self.core
        asked = []

        def fetch():
            asked.append(True)
            return self.predict(gt)

        try:
            # predictions are fetched when the core needs them: over the bus the wait overlaps its own work
            request = core.step(gt, now=now, fetch_predictions=fetch if self.predict is not None else None)
            if self.predict is not None and not asked:
                fetch()  # a frame the core refused: a stateful predictor still sees every planned frame
        except Exception as exc:  # the core must never silence the agent
            log.exception("pipeline core failed on tick %d", gt.tick)
            self.counts["errors"] += 1
            return self._brake(gt, f"pipeline error: {type(exc).__name__}: {exc}")
        if isinstance(request, SafeStop):
            self.counts["safe_stop"] += 1
            core.observe_reply(None)
            return self._brake(gt, f"{request.reason}: {request.detail}")
        if request.options.collision_check != self.collision_check:
            request.options = msgspec.structs.replace(request.options, collision_check=self.collision_check)
        if self.on_request is not None:
            self.on_request(request)
        note = ""
        reply: PlanReply | None = None
        try:
            reply = self.plan(request)
        except Exception as exc:
            note = f"planner: {type(exc).__name__}: {exc}"
        if reply is not None:
            if self.on_reply is not None:
                self.on_reply(reply)
            if reply.request_id != request.request_id:
                note, reply = f"planner answered {reply.request_id!r} for {request.request_id!r}", None
            elif reply.status == "error" or reply.trajectory is None:
                err = reply.error
                note, reply = (f"planner error: {err.code}: {err.message}" if err else "planner error"), None
        if reply is None:
            core.observe_reply(None)
            return self._brake(gt, note)
        core.observe_reply(reply)
        self.counts["planned" if reply.status == "ok" else "fallback"] += 1
        return AgentCommand(
            session=core.session or gt.session,
            tick=gt.tick,
            stamp=gt.stamp,
            trajectory=_steady_curvature(reply.trajectory),
            status=reply.status,
            mode=reply.mode,
            source="planner",
            note="" if reply.status == "ok" else "planner fallback",
            hold_ticks=self._hold_ticks if reply.status == "ok" else 0,
        )

    def _brake(self, gt: GroundTruth, note: str) -> AgentCommand:
        self.counts["fallback"] += 1
        if self.counts["fallback"] & (self.counts["fallback"] - 1) == 0:
            log.warning("tick %d: braking fallback (%s)", gt.tick, note)
        return fallback_command(
            self.core.session or gt.session, gt.tick, gt.stamp, gt.ego, note, decel=self.fallback_decel
        )
