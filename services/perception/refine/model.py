"""The proposal refiner: a PointNet over each proposal's crop (Qi et al. 2017, "PointNet", sec. 4.2, shrunk),
in the spirit of two-stage LiDAR detectors that classify and re-fit geometric proposals (e.g. Qi et al.
2018, "Frustum PointNets": a box-estimation PointNet on the points of each proposal, in its own frame).

* Per point: a shared MLP (POINT_FEATURES -> point_channels) with ReLU, then a max over the crop's
  (masked) points: one order-invariant vector per proposal.
* Joined with the proposal's GLOBAL features (range, viewing direction, classical box, class, confidence)
  and passed through the head MLP to
  - class logits over (background, vehicle, pedestrian, cyclist): background = no object there (a wall,
    a pole, a hedge, a fragment); the detection's confidence is its class's softmax probability;
  - per class (the box of a car differs from a person's): the box deltas of :func:`.crops.box_frame_delta`
    (centre shift in the proposal frame, log size ratios to the class's anchor, heading residual) and
    the heading bin's two logits (heading kept, or turned by 90 degrees);
  - the quality: the BEV IoU the re-fitted box will have with the true one (a logit; IoU-aware scoring,
    after Jiang et al. 2018, "IoU-Net"): the confidence is the class probability times it, so that AP,
    which ranks by confidence, sees the well-fitted boxes first.

The architecture is fully described by :class:`RefinerConfig` (saved beside the weights as JSON).
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

import torch
from torch import nn

from services.perception.refine.crops import CLASSES, DELTAS, GLOBAL_FEATURES, POINT_FEATURES

LABELS = ("background", *CLASSES)


@dataclass(frozen=True)
class RefinerConfig:
    point_channels: tuple[int, ...] = (32, 64, 128)
    head_channels: tuple[int, ...] = (128, 64)

    def to_json(self) -> dict:
        d = asdict(self)
        return {k: list(v) for k, v in d.items()}

    @staticmethod
    def from_json(d: dict) -> RefinerConfig:
        return RefinerConfig(
            point_channels=tuple(int(c) for c in d["point_channels"]),
            head_channels=tuple(int(c) for c in d["head_channels"]),
        )


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers)


# Fixed input scaling (not learned): metres to O(1).
POINT_SCALE = (1 / 3.0, 1 / 2.0, 1 / 2.0, 1 / 3.0)
GLOBAL_SCALE = (1.0, 1.0, 1.0, 1 / 4.5, 1 / 1.8, 1 / 1.5, 1.0, 1.0, 1.0, 1.0, 1.0)


class Refiner(nn.Module):
    """Crops (K, P, POINT_FEATURES), mask (K, P), global (K, GLOBAL_FEATURES) -> (class logits (K, 4),
    deltas (K, 3, 5), heading-bin logits (K, 3, 2), quality logits (K,)), per class in CLASSES order."""

    def __init__(self, config: RefinerConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or RefinerConfig()
        self.register_buffer("point_scale", torch.tensor(POINT_SCALE), persistent=False)
        self.register_buffer("global_scale", torch.tensor(GLOBAL_SCALE), persistent=False)
        self.points = _mlp([POINT_FEATURES, *c.point_channels])
        self.head = _mlp([c.point_channels[-1] + GLOBAL_FEATURES, *c.head_channels])
        self.classify = nn.Linear(c.head_channels[-1], len(LABELS))
        self.regress = nn.Linear(c.head_channels[-1], len(CLASSES) * DELTAS)
        self.heading = nn.Linear(c.head_channels[-1], len(CLASSES) * 2)
        self.quality = nn.Linear(c.head_channels[-1], 1)
        for layer in (self.regress, self.heading):  # start at the proposal with the class's anchor size
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def forward(self, pts: torch.Tensor, mask: torch.Tensor, glob: torch.Tensor):
        f = self.points(pts * self.point_scale) * mask[..., None]  # ReLU outputs >= 0: padding never wins the max
        pooled = f.max(dim=1).values
        h = self.head(torch.cat((pooled, glob * self.global_scale), dim=1))
        k = len(h)
        return (
            self.classify(h),
            self.regress(h).view(k, len(CLASSES), DELTAS),
            self.heading(h).view(k, len(CLASSES), 2),
            self.quality(h)[:, 0],
        )
