"""The junction rule's deadlock breaker (rule 5 of services/simulator/world/traffic.py).

Town01's T-junction at x = 338: an NPC drives east on 1:0:1 to go straight on across it (41:0:1);
the ego turns left from the westbound road 0:0:-1 (connector 46:0:-1), whose path crosses the NPC's.
An ego standing on its connector occupies the junction; before the breaker the NPC waited for it
for ever while the ego, yielding to the NPC, waited too (unprotected_left_turn seed 2).
The light of the NPC's approach is held green (the loop never updates the lights).
"""

from __future__ import annotations

import numpy as np
import pytest

from paas.maps import LaneKey
from services.simulator.world.geometry import overlapping_pairs
from services.simulator.world.lights import LightController
from services.simulator.world.network import network_for
from services.simulator.world.traffic import DEADLOCK_S, EgoView, Traffic, VehicleSpec

DT = 0.05
NO_PEDS = np.zeros(0)


@pytest.fixture(scope="module")
def junction(town):
    net = network_for(town("Town01"))
    approach, straight, left = (net.index[LaneKey(*k)] for k in (("1", 0, 1), ("41", 0, 1), ("46", 0, -1)))
    return net, approach, straight, left


def _setup(junction, ego_s: float, ego_v: float):
    net, approach, straight, left = junction
    rng = np.random.default_rng(0)
    lights = LightController(net, rng)
    lights.set_state(int(lights.light_of_lane[straight]), "green", now=0.0)
    spec = VehicleSpec("car", approach, net.length[approach] - 20.0, v=4.0, speed=8.0, random_driver=False)
    spec.route = [straight]
    tr = Traffic(net, rng, [spec])
    x, y, h, _ = net.pose(left, ego_s)
    ego = EgoView(x=x, y=y, yaw=h, v=ego_v, lane=left, s=ego_s)
    return tr, lights, ego


def _drive(tr, lights, ego, seconds: float):
    """Step the NPC beside a frozen ego; per step (t, lane, s, v, front to the entry, overlaps with the ego)."""
    net = tr.net
    log, t = [], 0.0
    for _ in range(round(seconds / DT)):
        tr.step(t, DT, ego, lights, NO_PEDS, NO_PEDS)
        t = round(t + DT, 9)
        front = net.length[tr.lane[0]] - tr.s[0] - 0.5 * tr.length[0] if not net.in_junction[tr.lane[0]] else -1.0
        hit = overlapping_pairs(
            [tr.x[0], ego.x],
            [tr.y[0], ego.y],
            [tr.yaw[0], ego.yaw],
            [tr.length[0], ego.length],
            [tr.width[0], ego.width],
        )
        log.append((t, int(tr.lane[0]), float(tr.s[0]), float(tr.v[0]), float(front), bool(hit)))
    return log


def test_npc_at_the_line_goes_past_an_ego_standing_in_the_box(junction):
    """The ego stands at the start of its left turn, clear of the NPC's path: after the breaker's wait the NPC goes."""
    _, approach, straight, _ = junction
    tr, lights, ego = _setup(junction, ego_s=3.2, ego_v=0.0)
    log = _drive(tr, lights, ego, 20.0)
    # It first yields to the occupant: stops at its line ...
    stood = [t for t, lane, _, v, front, _ in log if lane == approach and v < 0.05 and 0.0 < front < 4.0]
    assert stood, "the NPC never waited at the line"
    # ... for the breaker's time, then enters and crosses without touching the ego.
    entered = next(t for t, lane, *_ in log if lane == straight)
    assert entered >= stood[0] + DEADLOCK_S
    assert entered < stood[0] + DEADLOCK_S + 4.0
    assert not any(hit for *_, hit in log)
    assert log[-1][1] not in (approach, straight) and log[-1][3] > 2.0  # through the junction, driving on


def test_npc_keeps_yielding_to_an_ego_moving_through_the_box(junction):
    """A moving occupant (it will pass the conflict point) is always waited for: no breaker."""
    _, approach, _, _ = junction
    tr, lights, ego = _setup(junction, ego_s=3.2, ego_v=3.0)
    log = _drive(tr, lights, ego, 15.0)
    assert all(lane == approach for _, lane, *_ in log)
    assert log[-1][3] < 0.05 and 0.0 < log[-1][4] < 4.0  # standing at its line
    assert float(tr.diag["blocker"][0]) == -1  # held by the ego


def test_npc_past_the_breaker_still_stops_for_an_ego_standing_in_its_path(junction):
    """The ego stands across the NPC's lane (mid-turn): the breaker lets the NPC in, its corridor check stops it."""
    _, _, straight, _ = junction
    tr, lights, ego = _setup(junction, ego_s=13.0, ego_v=0.0)
    log = _drive(tr, lights, ego, 20.0)
    assert not any(hit for *_, hit in log)
    assert log[-1][3] < 0.05  # standing short of the ego's body
    assert all(lane != straight or s < 10.0 for _, lane, s, *_ in log)
