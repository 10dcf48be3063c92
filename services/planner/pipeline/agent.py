"""The agent of one session frame by frame: world -> plan request -> planner -> AgentCommand.

Bus-free, so the Zenoh adapter (`service.py`) and in-process closed loops (tests, quick evaluations)
share it; `plan` is any callable from PlanRequest to PlanReply — `PlannerClient.plan` over Zenoh, or
`Planner.plan` in-process; `predict` (optional) gives map-based hypotheses per actor id and the
time they are valid from, used (when fresh) instead of the planner's constant-velocity assumption. It never stays silent: stale inputs, the ego off the route, a core
failure, a planner exception or an error reply all become a braking fallback command.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence

import msgspec

from schemas.planner import PlanReply, PlanRequest, Prediction
from schemas.session import AgentCommand, GroundTruth
from services.planner.pipeline.core import PipelineCore, SafeStop, fallback_command

log = logging.getLogger("paas.pipeline")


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
    ) -> None:
        self.core, self.plan, self.fallback_decel = core, plan, fallback_decel
        self.predict = predict
        self.on_request, self.on_reply = on_request, on_reply
        self.counts = {"frames": 0, "planned": 0, "held": 0, "fallback": 0, "safe_stop": 0, "errors": 0}
        self._last: AgentCommand | None = None

    def __call__(self, gt: GroundTruth, now: float | None = None) -> AgentCommand:
        """The command answering frame `gt` (`now`: the sim clock, for freshness)."""
        self.counts["frames"] += 1
        held = self._hold(gt, now)
        if held is not None:
            return held
        command = self._plan(gt, now)
        self._last = command if command.status == "ok" else None
        return command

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
        return msgspec.structs.replace(last, tick=gt.tick, note="held until the next replan")

    def _plan(self, gt: GroundTruth, now: float | None) -> AgentCommand:
        core = self.core
        try:
            found = self.predict(gt) if self.predict is not None else None
            predictions, stamp = found if found is not None else (None, None)
            request = core.step(gt, now=now, predictions=predictions, predictions_stamp=stamp)
        except Exception as exc:  # the core must never silence the agent
            log.exception("pipeline core failed on tick %d", gt.tick)
            self.counts["errors"] += 1
            return self._brake(gt, f"pipeline error: {type(exc).__name__}: {exc}")
        if isinstance(request, SafeStop):
            self.counts["safe_stop"] += 1
            core.observe_reply(None)
            return self._brake(gt, f"{request.reason}: {request.detail}")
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
            trajectory=reply.trajectory,
            status=reply.status,
            mode=reply.mode,
            source="planner",
            note="" if reply.status == "ok" else "planner fallback",
        )

    def _brake(self, gt: GroundTruth, note: str) -> AgentCommand:
        self.counts["fallback"] += 1
        if self.counts["fallback"] & (self.counts["fallback"] - 1) == 0:
            log.warning("tick %d: braking fallback (%s)", gt.tick, note)
        return fallback_command(
            self.core.session or gt.session, gt.tick, gt.stamp, gt.ego, note, decel=self.fallback_decel
        )
