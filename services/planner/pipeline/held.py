"""Which frames the pipeline will answer with its held plan, read from its own commands (pure, no Zenoh).

The pipeline replans every 0.1 s, two 0.05 s ticks: the frame after a freshly planned command (status ok,
no note) is answered at once with the held plan, reading no predictions and asking no planner. Services
that see the commands use this to save work or reorder it: the prediction service skips those frames, the
simulator steps the NPCs first and scores such a frame later. In lockstep the plan's command says so itself
(`hold_ticks`: the frames it covers, for any replan period) and the pipeline sends nothing for them. Should
the pipeline plan two frames in a row (a replan period of one tick), no frame is taken as held any more for
the session.
"""

from __future__ import annotations

from schemas.session import AgentCommand, GroundTruth


class HeldFrames:
    """From the commands seen so far: will the pipeline hold frame `tick`? (False when unknown.)"""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self._fresh: dict[int, bool] = {}  # tick -> its command was a fresh plan
        self._covered_until = -1  # the last tick a fresh plan announced it holds for
        self.skipped = 0  # frames answered True by `held`

    def on_command(self, cmd: AgentCommand) -> bool:
        """Note one command; True when it turned the rule off (the pipeline plans consecutive frames)."""
        fresh = cmd.status == "ok" and not cmd.note
        turned_off = False
        if fresh and self._fresh.get(cmd.tick - 1):  # planned right after a plan: it replans every frame
            turned_off = self.enabled
            self.enabled = False
        self._fresh[cmd.tick] = fresh
        if fresh and cmd.hold_ticks > 0:
            self._covered_until = max(self._covered_until, cmd.tick + cmd.hold_ticks)
        for old in [t for t in self._fresh if t < cmd.tick - 4]:
            del self._fresh[old]
        return turned_off

    def will_hold(self, tick: int) -> bool:
        """True when frame `tick` follows a fresh plan, or a fresh plan announced it holds `tick`
        (`AgentCommand.hold_ticks`), so the pipeline holds it."""
        if not self.enabled:
            return False
        if self._fresh.get(tick - 1, False):
            return True
        last = max(self._fresh, default=None)
        return last is not None and last < tick <= self._covered_until

    def held(self, gt: GroundTruth) -> bool:
        """`will_hold(gt.tick)`, counted in `skipped`."""
        if self.will_hold(gt.tick):
            self.skipped += 1
            return True
        return False
