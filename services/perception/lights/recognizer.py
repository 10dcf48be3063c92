"""Traffic-light recognition per camera frame: gate, project, crop, classify (pure core, no middleware).

For one image and one ego pose (ground truth or the localization estimate: an input, never read from
the world), :meth:`LightRecognizer.observe`

1. asks the :class:`~services.perception.lights.roi.JunctionGate` for the next signalised junction entry
   on the route (the lights that control the ego's lane there, nothing else);
2. projects each head of those lights (map positions + the signal model) into the image: the ROIs,
   re-centred on the dark housing blob found around them (:func:`refine_roi`: absorbs the pose error);
3. crops every ROI, resizes it to the network input (OpenCV, area interpolation) and classifies all crops
   in one batch with :class:`~services.perception.lights.model.LightNet` (softmax probabilities);
4. returns Z_ego = [P_ego, state]: the stop line in the body frame and the state with its confidence,
   per light (its most confident head) and fused (the most confident light) for the junction.

A light whose ROI falls outside the image, whose housing spans fewer than `min_housing_px` pixels, or
whose best class has a probability under `min_confidence` (typically occluded by a vehicle ahead) is
reported with state `unknown`; no guarded junction within range gives state `off` (nothing governs).
A consumer should treat `unknown` at a signalised junction like red (stop if able).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from paas.maps import RoadMap
from schemas.camera import CameraImage, ImageError, LightObservations, TrafficLightObservation, decode_image
from schemas.common import ErrorInfo
from schemas.perception import Extrinsics
from schemas.session import Route
from services.perception.lights.model import CLASSES, WEIGHTS, LightNet, load
from services.perception.lights.roi import JunctionGate, SignalModel, housing_roi, to_body


@dataclass(frozen=True)
class RecognizerConfig:
    max_distance: float = 80.0  # m along the route to the next guarded stop line
    min_housing_px: float = 8.0  # projected housing height below which a light is not classified
    min_confidence: float = 0.6  # below this probability of the best class the light is 'unknown' (occluded)
    pose_sigma: float = 0.5  # m: ego-pose error the search window around each projected head must cover
    refine: bool = True  # re-centre each ROI on the dark housing found in the search window
    housing_max_value: int = 55  # max(R, G, B) of housing pixels (the body is near-black)
    signal: SignalModel = field(default_factory=SignalModel)
    weights: Path = WEIGHTS


def crop_input(rgb: np.ndarray, roi: tuple[int, int, int, int], h: int, w: int) -> np.ndarray:
    """The (3, h, w) float32 network input of an ROI of an RGB image (values in [0, 1])."""
    u0, v0, u1, v1 = roi
    patch = rgb[v0:v1, u0:u1]
    patch = cv2.resize(patch, (w, h), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(patch.transpose(2, 0, 1), dtype=np.float32) / 255.0


def refine_roi(
    rgb: np.ndarray,
    roi: tuple[int, int, int, int],
    size_px: float,
    grow_px: float,
    model: SignalModel,
    max_value: int = 55,
) -> tuple[int, int, int, int]:
    """Re-centre the projected ROI on the housing: the dark blob of the expected size near it (else `roi`).

    The projected ROI moves with the pose error (0.5 m at 60 m is about one housing width); the housing is
    the only near-black object of its size, so inside the ROI grown by `grow_px` the connected components
    of pixels with max(R, G, B) <= `max_value` are measured (OpenCV), the one whose height is 0.45-1.6x
    the expected `size_px` and nearest to the projected centre wins, and the ROI is rebuilt around its
    bounding box with the signal model's margin (as :func:`~services.perception.lights.roi.housing_roi`).
    """
    h, w = rgb.shape[:2]
    u0, v0, u1, v1 = roi
    g = int(np.ceil(grow_px))
    a0, b0, a1, b1 = max(u0 - g, 0), max(v0 - g, 0), min(u1 + g, w), min(v1 + g, h)
    window = rgb[b0:b1, a0:a1]
    if window.size == 0:
        return roi
    mask = (window.max(axis=2) <= max_value).astype(np.uint8)
    n, _, stats, cent = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return roi
    bw, bh = stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT]
    ok = (
        (bh >= 0.45 * size_px) & (bh <= 1.6 * size_px + 2) & (bw <= bh) & (stats[1:, cv2.CC_STAT_AREA] >= 0.2 * bw * bh)
    )
    if not ok.any():
        return roi
    cu, cv_ = 0.5 * (u0 + u1) - a0, 0.5 * (v0 + v1) - b0
    d2 = (cent[1:, 0] - cu) ** 2 + (cent[1:, 1] - cv_) ** 2
    k = int(np.argmin(np.where(ok, d2, np.inf))) + 1
    x0, y0 = stats[k, cv2.CC_STAT_LEFT] + a0, stats[k, cv2.CC_STAT_TOP] + b0
    x1, y1 = x0 + stats[k, cv2.CC_STAT_WIDTH], y0 + stats[k, cv2.CC_STAT_HEIGHT]
    # The projected ROI was the housing's (sqrt(2)-wide containing box) grown by the margin; rebuild alike.
    gu = model.margin * (x1 - x0) * 1.4 + model.margin_px
    gv = model.margin * (y1 - y0) + model.margin_px
    out = (int(max(x0 - gu, 0)), int(max(y0 - gv, 0)), int(min(x1 + gu, w)), int(min(y1 + gv, h)))
    return out if out[2] - out[0] >= 2 and out[3] - out[1] >= 2 else roi


class LightRecognizer:
    """One route's traffic-light recogniser (see module doc)."""

    def __init__(
        self,
        roadmap: RoadMap,
        route: Route,
        config: RecognizerConfig | None = None,
        model: LightNet | None = None,
    ) -> None:
        self.config = config or RecognizerConfig()
        self.gate = JunctionGate(roadmap, route.x, route.y, route.lanes, self.config.max_distance)
        self.model = model if model is not None else load(self.config.weights)
        self.model.eval()
        self.errors = 0

    def classify(self, batch: np.ndarray) -> np.ndarray:
        """Class probabilities (N, 4) of network inputs (N, 3, h, w)."""
        if len(batch) == 0:
            return np.zeros((0, len(CLASSES)), dtype=np.float32)
        with torch.no_grad():
            logits = self.model(torch.from_numpy(batch))
            return torch.softmax(logits, dim=1).numpy()

    def observe_rgb(
        self,
        rgb: np.ndarray,
        K: np.ndarray,
        mount: Extrinsics,
        pose: tuple[float, float, float],
        *,
        session: str,
        tick: int,
        stamp: float,
        pose_source: str = "ground_truth",
    ) -> LightObservations:
        """Observations of a decoded (H, W, 3) RGB frame seen from the ego body pose (x, y, yaw)."""
        t0 = time.perf_counter()
        cfg = self.config
        height, width = rgb.shape[:2]
        entry, dist = self.gate.next_entry(pose[0], pose[1])
        out = LightObservations(session=session, tick=tick, stamp=stamp, pose_source=pose_source)  # type: ignore[arg-type]
        if entry is None:
            out.latency = time.perf_counter() - t0
            return out
        mc = self.model.config
        rois, inputs, owner = [], [], []
        for n, k in enumerate(entry.signals):
            for hx, hy in self.gate.heads[k]:
                roi, size = housing_roi(hx, hy, pose, K, mount, width, height, cfg.signal)
                if roi is None or size < cfg.min_housing_px:
                    continue
                if cfg.refine:
                    depth = max(float(np.hypot(hx - pose[0], hy - pose[1])), 1.0)
                    grow = K[0, 0] * cfg.pose_sigma * 2.0 / depth  # 2 sigma of lateral error, in pixels
                    roi = refine_roi(rgb, roi, size, grow, cfg.signal, cfg.housing_max_value)
                rois.append(roi)
                owner.append(n)
                inputs.append(crop_input(rgb, roi, mc.input_h, mc.input_w))
        probs = self.classify(np.stack(inputs) if inputs else np.zeros((0, 3, mc.input_h, mc.input_w), np.float32))
        sx, sy = to_body(entry.stop_x, entry.stop_y, pose)
        best = None
        for n, k in enumerate(entry.signals):
            sig = self.gate.signals[k]
            ob = TrafficLightObservation(
                signal=sig.id,
                junction=entry.junction,
                lane=entry.connector,
                state="unknown",
                stop_x=sx,
                stop_y=sy,
                stop_map_x=entry.stop_x,
                stop_map_y=entry.stop_y,
                distance=dist,
            )
            # The light's most confident head decides (the near one may be occluded or out of view).
            heads = [j for j, o in enumerate(owner) if o == n]
            if heads:
                j = max(heads, key=lambda i: float(probs[i].max()))
                p = probs[j]
                c = int(np.argmax(p))
                ob.probabilities = [float(v) for v in p]
                ob.roi = [float(v) for v in rois[j]]
                if p[c] >= cfg.min_confidence:
                    ob.state = CLASSES[c]  # type: ignore[assignment]
                    ob.confidence = float(p[c])
                    if best is None or ob.confidence > best.confidence:
                        best = ob
            out.observations.append(ob)
        out.junction = entry.junction
        if best is None:
            out.state, out.confidence = "unknown", 0.0
        else:
            out.state, out.confidence = best.state, best.confidence
        out.latency = time.perf_counter() - t0
        return out

    def observe(
        self, msg: CameraImage, pose: tuple[float, float, float], pose_source: str = "ground_truth"
    ) -> LightObservations:
        """Observations of a CameraImage; a bad image gives status 'error' (counted in `errors`)."""
        t0 = time.perf_counter()
        try:
            rgb = decode_image(msg)
        except ImageError as exc:
            self.errors += 1
            return LightObservations(
                session=msg.session,
                tick=msg.tick,
                stamp=msg.stamp,
                pose_source=pose_source,  # type: ignore[arg-type]
                status="error",
                error=ErrorInfo(code="invalid_value", message=f"image: {exc}"),
                state="unknown",
            )
        K = np.asarray(msg.K, dtype=float).reshape(3, 3)
        out = self.observe_rgb(
            rgb, K, msg.extrinsics, pose, session=msg.session, tick=msg.tick, stamp=msg.stamp, pose_source=pose_source
        )
        out.latency = time.perf_counter() - t0
        return out
