"""The simulator's CommandBox: which command answers a lockstep tick (services/simulator/service.py)."""

from __future__ import annotations

import threading
import time

from schemas.planner import Trajectory
from schemas.session import AgentCommand
from services.simulator.service import CommandBox

TRAJ = Trajectory(t=[0.0], x=[0.0], y=[0.0], yaw=[0.0], v=[0.0], a=[0.0], kappa=[0.0])


def _command(tick: int, hold_ticks: int = 0) -> AgentCommand:
    return AgentCommand(session="s", tick=tick, stamp=0.05 * tick, trajectory=TRAJ, hold_ticks=hold_ticks)


def test_a_command_answers_its_tick_and_the_ticks_it_announces_it_holds_for():
    box = CommandBox()
    assert box.wait_for(0, 0.01) is None
    plan = _command(4, hold_ticks=1)
    box.put(plan)
    assert box.wait_for(4, 0.0) is plan
    assert box.wait_for(5, 0.0) is plan  # announced: no wait for an answer the simulator already has
    t0 = time.perf_counter()
    assert box.wait_for(6, 0.05) is None  # not announced: waits its deadline
    assert time.perf_counter() - t0 >= 0.04
    box.put(_command(3))  # an older answer never replaces a newer one
    assert box.wait_for(5, 0.0) is plan


def test_a_waiting_tick_wakes_for_its_answer():
    box = CommandBox()
    box.put(_command(1))
    answer = _command(2)
    threading.Timer(0.05, box.put, args=(answer,)).start()
    assert box.wait_for(2, 5.0) is answer
