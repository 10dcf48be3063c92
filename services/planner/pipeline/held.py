"""Which frames the pipeline will answer with its held plan, read from its own commands (pure, no Zenoh).

The pipeline replans every 0.1 s, two 0.05 s ticks: the frame after a freshly planned command (status ok,
no note) is answered at once with the held plan, reading no predictions and asking no planner. Services
that see the commands use this to save work or reorder it: the prediction service skips those frames, the
simulator steps the world while the quick answer is on its way. Should the pipeline plan two frames in a
row (a replan period of one tick), no frame is taken as held any more for the session.
"""

from __future__ import annotations

from schemas.session import AgentCommand, GroundTruth


class HeldFrames:
    """From the commands seen so far: will the pipeline hold frame `tick`? (False when unknown.)"""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self._fresh: dict[int, bool] = {}  # tick -> its command was a fresh plan
        self.skipped = 0  # frames answered True by `held`

    def on_command(self, cmd: AgentCommand) -> bool:
        """Note one command; True when it turned the rule off (the pipeline plans consecutive frames)."""
        fresh = cmd.status == "ok" and not cmd.note
        turned_off = False
        if fresh and self._fresh.get(cmd.tick - 1):  # planned right after a plan: it replans every frame
            turned_off = self.enabled
            self.enabled = False
        self._fresh[cmd.tick] = fresh
        for old in [t for t in self._fresh if t < cmd.tick - 4]:
            del self._fresh[old]
        return turned_off

    def will_hold(self, tick: int) -> bool:
        """True when frame `tick` follows a fresh plan, so the pipeline holds it."""
        return self.enabled and self._fresh.get(tick - 1, False)

    def held(self, gt: GroundTruth) -> bool:
        """`will_hold(gt.tick)`, counted in `skipped`."""
        if self.will_hold(gt.tick):
            self.skipped += 1
            return True
        return False
