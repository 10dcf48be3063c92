"""Traffic-light recognition per camera frame: gate, project, crop, classify (pure core, no middleware).

For one image and one ego pose (ground truth or the localization estimate: an input, never read from
the world), :meth:`LightRecognizer.observe`

1. asks the :class:`~services.perception.lights.roi.JunctionGate` for the next signalised junction entry
   on the route (the lights that control the ego's lane there, nothing else);
2. projects each head of those lights (map positions + the signal model) into the image: the ROIs;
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
    signal: SignalModel = field(default_factory=SignalModel)
    weights: Path = WEIGHTS


def crop_input(rgb: np.ndarray, roi: tuple[int, int, int, int], h: int, w: int) -> np.ndarray:
    """The (3, h, w) float32 network input of an ROI of an RGB image (values in [0, 1])."""
    u0, v0, u1, v1 = roi
    patch = rgb[v0:v1, u0:u1]
    patch = cv2.resize(patch, (w, h), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(patch.transpose(2, 0, 1), dtype=np.float32) / 255.0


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
