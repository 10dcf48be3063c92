"""Planner parameters and the driving-style factor.

One factor `style` in [0, 1] (0 cautious, 0.5 normal, 1 sporty) moves cost weights, time gap,
standstill distance and comfort limits by linear interpolation between three documented presets
(`STYLE_PRESETS`). Everything else is fixed vehicle/physics data. SI units throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np


@dataclass(frozen=True)
class StyleParams:
    """The style-dependent part: weights (dimensionless), gaps (m, s), comfort limits (SI)."""

    k_j: float  # weight of the squared-jerk integral J
    k_t: float  # weight of the terminal time T (s)
    k_d: float  # weight of the squared terminal lateral offset d_j^2 (m^2)
    k_s: float  # weight of the squared distance deviation (s_d - s_j)^2 (m^2)
    k_v: float  # weight of the squared speed deviation (s'_d - s'_j)^2 ((m/s)^2)
    k_p: float  # weight of the progress given up by target-point modes, (s'_d - mean s')^2 ((m/s)^2)
    k_lat: float  # weight of the lateral cost C_d in the total
    k_lon: float  # weight of the longitudinal cost C_s / C_v in the total
    D0: float  # standstill distance to a lead, bumper to bumper (m)
    tau: float  # constant time gap to a lead (s)
    j_max: float  # comfort jerk limit |s'''|, |d'''| (m/s^3)
    a_max: float  # acceleration limit |a| (m/s^2)
    a_lat_max: float  # lateral acceleration limit v^2 |kappa| (m/s^2)
    a_brake_comfort: float  # comfortable deceleration for yellow lights and the fallback (m/s^2)


STYLE_PRESETS: dict[str, StyleParams] = {
    "cautious": StyleParams(
        k_j=0.2,
        k_t=0.5,
        k_d=1.5,
        k_s=1.0,
        k_v=1.0,
        k_p=0.3,
        k_lat=1.0,
        k_lon=1.0,
        D0=6.0,
        tau=2.0,
        j_max=6.0,
        a_max=3.0,
        a_lat_max=2.0,
        a_brake_comfort=2.5,
    ),
    "normal": StyleParams(
        k_j=0.1,
        k_t=0.1,
        k_d=1.0,
        k_s=1.0,
        k_v=1.0,
        k_p=0.5,
        k_lat=1.0,
        k_lon=1.0,
        D0=5.0,
        tau=1.5,
        j_max=8.0,
        a_max=4.0,
        a_lat_max=3.0,
        a_brake_comfort=3.0,
    ),
    "sporty": StyleParams(
        k_j=0.05,
        k_t=0.0,
        k_d=0.5,
        k_s=1.0,
        k_v=2.0,
        k_p=1.0,
        k_lat=1.0,
        k_lon=1.0,
        D0=4.0,
        tau=1.0,
        j_max=10.0,
        a_max=5.0,
        a_lat_max=4.0,
        a_brake_comfort=3.5,
    ),
}


def style_params(style: float) -> StyleParams:
    """Interpolate the presets: 0 -> cautious, 0.5 -> normal, 1 -> sporty (linear in between)."""
    if not 0.0 <= style <= 1.0 or not np.isfinite(style):
        raise ValueError(f"style must be within 0..1, got {style}")
    lo, hi, w = ("cautious", "normal", style / 0.5) if style <= 0.5 else ("normal", "sporty", (style - 0.5) / 0.5)
    a, b = STYLE_PRESETS[lo], STYLE_PRESETS[hi]
    return StyleParams(**{f.name: (1 - w) * getattr(a, f.name) + w * getattr(b, f.name) for f in fields(a)})


@dataclass(frozen=True)
class PlannerParams:
    """Style-independent limits and model choices."""

    v_max: float = 25.0  # hard speed limit of the vehicle (m/s)
    kappa_max: float = 0.3  # |curvature| limit, a 3.3 m turning radius: CARLA junction turns reach 0.26 (1/m)
    a_emergency: float = 8.0  # emergency deceleration of the fallback (m/s^2)
    j_emergency: float = 20.0  # jerk limit of the emergency ramp (m/s^3)
    min_one_minus_kd: float = 0.2  # offsets with 1 - kappa d below this are not sampled
    low_speed: float = 2.0  # below this speed (m/s) the lateral motion is planned as d(s), not d(t)
    p_min: float = 0.1  # hypotheses at least this likely are hard collision constraints
    k_risk: float = 50.0  # cost per unit probability of overlapping an unlikely hypothesis
    disks: int = 3  # ego/vehicle disk model: 3 or 5
    collision_margin: float = 0.2  # extra clearance added to every disk radius (m)
    # Lateral clearance to cyclists (m): a cyclist's box is widened by this on each side before its disks are
    # fitted (obstacles.py). Passing a 1.8 x 0.7 m bicycle, the 4.5 x 1.8 m ego then keeps a side gap of at least
    # 1.26 m instead of 0.58 m (R_ego + R_cyc + collision_margin - half widths, disk centres abreast); traffic
    # codes ask 1.5 m when passing cyclists in town (German StVO 5(4)). Not in the paper (extension).
    cyclist_margin: float = 0.75
    # Lateral clearance to vehicles ahead moving the ego's way (centre past the ego's, heading within 45 deg, at
    # vehicle_margin_speed or faster; obstacles.side_margins), the same widening: abreast, a 4.5 x 1.8 m pair
    # then keeps a side gap of 1.16 m instead of 0.74 m (3-disk radii 1.17 + 1.59 + collision_margin).
    # Passing such a vehicle half a lane over (a sub-lane "nudge") at a 0.5 m gap is what a cutting-in car
    # hits; Apollo-style planners never nudge moving vehicles at all. Not in the paper (extension).
    vehicle_margin: float = 0.5
    vehicle_margin_speed: float = 2.0
    # Below low_speed, an edge the ego already overlaps (or is within this of) at t = 0 may be overlapped this much
    # more (m): a car stopped at the lane's edge with its heading 10-15 deg off the path sweeps its front corner
    # out while it turns back, and with no slack no candidate could ever move it (unprotected_left_turn seed 2
    # stood until the route timed out). Not in the paper (extension).
    off_road_restart_slack: float = 0.3
    start_overlap_tolerance: float = 1e-3  # a contact present at t = 0 may deepen by this much (round-off) (m)
    ignore_followers: bool = True  # vehicles behind in the ego's lane keep their own gap (see planner)
    corridor_margin: float = 0.3  # lateral margin for "in the same corridor" tests (m)
    stop_ignore_distance: float = 3.0  # stops farther than this off the path are ignored (m)
    stop_behind_tolerance: float = 1.0  # a stop up to this far behind the front bumper still holds (m)
    stitch_position_tolerance: float = 0.5  # ego within this of the previous plan: stitch (m)
    stitch_speed_tolerance: float = 1.0  # and within this speed (m/s)
    lead_lookahead_time: float = 8.0  # leads farther than v * this (plus 30 m) are ignored (s)
    gap_tolerance: float = 1.0  # a lead gap below D0 + tau s' may shrink by at most this much (m)

    def with_(self, **changes) -> PlannerParams:
        """Copy with some fields changed."""
        return replace(self, **changes)
