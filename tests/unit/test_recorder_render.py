"""`paas render`: the bird's-eye image puts each thing where the map frame says, in the paper's colours."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from paas import bus
from schemas import keys
from schemas.perception import Extrinsics, LidarSweep, encode_points
from schemas.planner import CandidateInfo, EgoState, PlanReply, PlanRequest, Polyline, RoadBounds, Trajectory
from schemas.session import Actor, EgoTruth, GroundTruth
from services.recorder.core import McapRecorder
from services.recorder.render import View, bgr, render_file
from services.recorder.scene import ACTOR_COLOR, BLUE, EGO_COLOR, LIDAR_COLOR, ORANGE, RED

SID = "render-test"
SIZE = (400, 300)
SCALE = 8.0


def _line(y: float, v: float, n: int = 31) -> tuple[list[float], list[float], list[float]]:
    return [float(i) for i in range(n)], [y] * n, [v] * n


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    """Two ticks: ego at the origin heading +x, an actor behind-left, a plan with a chosen path along y = 0
    at 9 m/s (red), a feasible candidate along y = +6 at 3 m/s (orange) and one along y = -6 at 0.2 m/s (blue)."""
    path = tmp_path / "r.mcap"
    ego = EgoTruth(x=0.0, y=0.0, yaw=0.0, v=9.0)
    actor = Actor(id="a", kind="vehicle", x=-15.0, y=8.0, yaw=0.0)
    x, y, v = _line(0.0, 9.0)
    traj = Trajectory(t=[0.1 * i for i in range(31)], x=x, y=y, yaw=[0.0] * 31, v=v, a=[0.0] * 31, kappa=[0.0] * 31)
    cands = [
        CandidateInfo(mode="velocity_keeping", T=4.0, d=d, x=cx, y=cy, v=cv, cost=1.0, feasible=True)
        for d, (cx, cy, cv) in ((6.0, _line(6.0, 3.0)), (-6.0, _line(-6.0, 0.2)))
    ]
    request = PlanRequest(
        request_id="q",
        stamp=0.0,
        ego=EgoState(x=0.0, y=0.0, yaw=0.0, v=9.0),
        reference_path=Polyline(x=[-20.0, 40.0], y=[0.0, 0.0]),
        road=RoadBounds(left=2.0, right=-2.0),
        desired_speed=9.0,
    )
    reply = PlanReply(request_id="q", mode="velocity_keeping", trajectory=traj, candidates=cands)
    with McapRecorder(path) as rec:
        for tick, t_ns in ((0, 1_000), (1, 60_000_000)):
            gt = GroundTruth(session=SID, tick=tick, stamp=0.05 * tick, ego=ego, actors=[actor])
            rec.write(keys.session_ground_truth(SID), bus.encode(gt), t_ns)
            if tick == 0:
                sweep = LidarSweep(
                    session=SID, tick=0, stamp_start=0.0, stamp_end=0.0, extrinsics=Extrinsics(z=1.9), count=1,
                    points=encode_points([[-10.0, -10.0, 0.0, 1.0]]),
                )  # fmt: skip
                rec.write(keys.session_lidar(SID), bus.encode(sweep), t_ns + 1)
                rec.write(keys.session_planner_request(SID), bus.encode(request), t_ns + 1)
                rec.write(keys.session_planner_reply(SID), bus.encode(reply), t_ns + 2)
    return path


def _near(img: np.ndarray, xy: tuple[float, float], color, tol: float = 30.0) -> bool:
    """Whether a pixel within 1 px of map point `xy` has `color` (anti-aliasing blurs line edges)."""
    ((u, v),) = View(*SIZE, SCALE, 0.0, 0.0).px(np.array(xy))
    patch = img[round(v) - 1 : round(v) + 2, round(u) - 1 : round(u) + 2].reshape(-1, 3).astype(float)
    return bool(np.min(np.linalg.norm(patch - np.array(bgr(color), dtype=float), axis=1)) <= tol)


def test_png_draws_each_layer_at_its_map_position(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "frame.png"
    assert render_file(recording, out, size=SIZE, scale=SCALE, candidates="recorded") == 1
    img = cv2.imread(str(out))
    assert img.shape == (SIZE[1], SIZE[0], 3)
    assert _near(img, (-1.5, 0.0), EGO_COLOR, tol=3)  # inside the ego box, behind the trajectory's start
    assert _near(img, (20.0, 0.0), RED)  # the chosen trajectory at 9 m/s
    assert _near(img, (20.0, 6.0), ORANGE)  # the 3 m/s candidate
    assert _near(img, (20.0, -6.0), BLUE)  # the 0.2 m/s candidate
    assert _near(img, (-15.0, 8.0), ACTOR_COLOR, tol=3)  # the actor's box
    assert _near(img, (-10.0, -10.0), LIDAR_COLOR, tol=3)  # the LiDAR return, moved into the map frame
    assert not _near(img, (20.0, 12.0), RED) and not _near(img, (20.0, 12.0), ORANGE)  # nothing drawn there


def test_gif_and_mp4_hold_one_frame_per_period(recording: Path, tmp_path: Path) -> None:
    kw = dict(size=SIZE, scale=SCALE, candidates="recorded", fps=20.0)
    assert render_file(recording, tmp_path / "a.gif", **kw) == 2
    ok, animation = cv2.imreadanimation(str(tmp_path / "a.gif"))
    assert ok and len(animation.frames) == 2
    assert render_file(recording, tmp_path / "a.mp4", **kw) == 2
    cap = cv2.VideoCapture(str(tmp_path / "a.mp4"))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == 2 and cap.get(cv2.CAP_PROP_FRAME_WIDTH) == SIZE[0]
    cap.release()


def test_unknown_format_and_empty_recording_fail_clearly(recording: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown output format"):
        render_file(recording, tmp_path / "x.bmp")
    empty = tmp_path / "empty.mcap"
    McapRecorder(empty).close()
    with pytest.raises(ValueError, match="no ground truth"):
        render_file(empty, tmp_path / "x.png", candidates="recorded")
