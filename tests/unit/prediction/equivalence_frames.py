r"""Fixed ground-truth frames and the predictions a reference core made of them.

Used by test_equivalence.py: optimisations of :class:`~services.prediction.predictor.Predictor`
must predict these frames as the recorded reference did.  First recorded from the core before the
latency work of issue #4 (commit b9463e8, which the optimised core matched); re-recorded once since,
deliberately, when leaders started to keep their observed acceleration in the IDM profiles
(``IdmParams.leader_accel``, a change of outputs; with ``leader_accel=False`` the current core still
matched the b9463e8 data), adding two frames with vehicles changing lanes (lane-change hypotheses).
The frames are stored, not regenerated, so the set does not move when the simulator changes:
synthetic frames on Town01 (vehicles exactly on graph nodes: coincident lane-end / lane-start nodes
tie in the matcher), and frames of the default quality scenarios (Town01, Town06, Town10HD: queues,
red lights, junctions, merges, lane changes).

Regenerate (only when a behaviour change is intended) with
``PYTHONPATH=REF:. python -m tests.unit.prediction.equivalence_frames``, where ``REF/pred_ref`` is
the implementation to record, as a package (e.g. services/prediction of a commit, imports
rewritten: ``git show b9463e8:services/prediction/predictor.py | sed 's/services\.prediction\./pred_ref./g'``
for predictor, rollout, longitudinal, paths, graph, matching, bench and __init__).
"""

from __future__ import annotations

import json
import pathlib
import zlib

import msgspec
import numpy as np

from schemas.session import GroundTruth

DATA = pathlib.Path(__file__).with_name("data")
FRAMES = DATA / "equivalence_frames.msgpack.zz"
GOLDEN = DATA / "equivalence_predictions.npz"
STATS = DATA / "equivalence_stats.json"
VARIANTS = {
    "default": {},
    "no_interaction": {"interaction": False},
    "no_turn_weighting": {"turn_weighting": False},
    "lane_changes": {"lane_change_cost": 5.0},
}
"""Predictor options per variant."""
VARIANT_FRAMES = {
    "default": None,
    "no_interaction": ("synthetic_50v50p_seed0", "red_light_queue@160"),
    "no_turn_weighting": ("synthetic_50v50p_seed0", "unprotected_left_turn@240"),
    "lane_changes": ("synthetic_50v50p_seed0", "red_light_queue@160"),
}
"""Frames each variant predicts (None: all)."""
SCENARIO_TICKS = {
    "red_light_queue": (60, 160, 300),
    "unprotected_left_turn": (80, 240),
    "right_turn_nearby_vehicle": (100,),
    "long_route_mixed": (40, 100, 400),  # 40: four vehicles changing lanes
    "merge_dense_traffic": (100, 240, 300),  # 240: one vehicle changing lanes
}


class Frame(msgspec.Struct):
    """One stored frame: its name, town and ground truth."""

    name: str
    town: str
    gt: GroundTruth


def load_frames() -> list[Frame]:
    """The stored frames."""
    return msgspec.msgpack.decode(zlib.decompress(FRAMES.read_bytes()), type=list[Frame])


def summarise(out: dict) -> dict[str, np.ndarray]:
    """Predictions as flat arrays: actor id per hypothesis, probability, dt and (K, 3, n + 1) x/y/yaw (float32)."""
    ids, probs, dts, traj = [], [], [], []
    for aid in sorted(out):
        for h in out[aid]:
            ids.append(aid)
            probs.append(h.probability)
            dts.append(h.dt)
            traj.append([h.x, h.y, h.yaw])
    return {
        "ids": np.array(ids, dtype=str),
        "probs": np.array(probs, float),
        "dts": np.array(dts, float),
        "traj": np.array(traj, np.float32).reshape(len(ids), 3, -1),
    }


def cases(frames: list[Frame]) -> list[tuple[str, str, Frame]]:
    """(case name, variant, frame) for every variant and each of its frames."""
    out = []
    for variant in VARIANTS:
        names = VARIANT_FRAMES[variant]
        for f in frames:
            if names is None or f.name in names:
                out.append((f"{variant}/{f.name}", variant, f))
    return out


def _record_frames() -> list[Frame]:
    from pred_ref.bench import make_frame
    from pred_ref.predictor import Predictor

    from paas.maps.towns import load_town
    from services.simulator.run import SimRun
    from services.simulator.world.scenario import load_scenario

    frames = []
    p01 = Predictor(load_town("Town01"))
    for seed, (nv, npd) in enumerate(((50, 50), (30, 10), (80, 0))):
        frames.append(Frame(f"synthetic_{nv}v{npd}p_seed{seed}", "Town01", make_frame(p01, nv, npd, seed=seed)))
    for name, ticks in SCENARIO_TICKS.items():
        scenario = load_scenario(name)
        run = SimRun(scenario)
        for tick in range(1, max(ticks) + 1):
            gt = run.advance(None)
            if tick in ticks:
                frames.append(Frame(f"{name}@{tick}", scenario.town, gt))
    return frames


def main() -> None:
    """Record the frames and the reference implementation's predictions of them."""
    from pred_ref.predictor import Predictor

    from paas.maps.towns import load_town

    DATA.mkdir(exist_ok=True)
    frames = _record_frames()
    FRAMES.write_bytes(zlib.compress(msgspec.msgpack.encode(frames), 9))
    frames = load_frames()
    arrays, stats = {}, {}
    predictors: dict[tuple[str, str], Predictor] = {}
    for case, variant, f in cases(frames):
        key = (variant, f.town)
        if key not in predictors:
            predictors[key] = Predictor(load_town(f.town), **VARIANTS[variant])
        p = predictors[key]
        out = p.predict(f.gt)
        for k, v in summarise(out).items():
            arrays[f"{case}|{k}"] = v
        stats[case] = dict(p.stats)
    np.savez_compressed(GOLDEN, **arrays)
    STATS.write_text(json.dumps(stats, indent=1, sort_keys=True) + "\n")
    print(f"{len(frames)} frames, {len(stats)} cases -> {GOLDEN} ({GOLDEN.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
