"""A compact PointPillars-style BEV detector with a centre-heatmap head (torch).

* **Pillar feature net** (Lang et al. 2019, "PointPillars", sec. 2.1): each point's 9 features
  (:mod:`.pillars`, scaled to O(1)) go through a shared linear layer + batch norm + ReLU and are reduced
  per pillar by a max (`scatter_reduce`), giving a C-channel vector per occupied pillar, scattered into
  a (C, n, n) BEV pseudo-image (empty pillars are zero).
* **Backbone** (PointPillars sec. 2.2, shrunk): three stages of 3x3 convolutions at strides 2, 4, 8 of
  the pillar grid; each stage is brought to stride 2 (1x1 conv + nearest upsampling) and summed.
* **Head** (Zhou et al. 2019 "Objects as Points"; Yin et al. 2021 "CenterPoint"): at every stride-2
  cell, a per-class centre heatmap (sigmoid logits) and the box regression: sub-cell offset (2), centre
  height (1), log size (3: l, w, h) and heading as (sin 2 yaw, cos 2 yaw) (2: a box's heading is only
  known modulo pi from its points, like the classical L-shape fit).

The architecture is fully described by :class:`ModelConfig` (saved beside the weights as JSON).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from services.perception.learned.pillars import FEATURES, Grid, Pillars

CLASSES = ("vehicle", "pedestrian", "cyclist")
REG = 8  # dx, dy, z, log l, log w, log h, sin 2yaw, cos 2yaw
POSITION_SCALE = 70.4  # m: point x, y features are divided by this (independent of the grid window)


@dataclass(frozen=True)
class ModelConfig:
    grid: Grid = field(default_factory=Grid)
    pfn_channels: int = 16
    channels: tuple[int, int, int] = (16, 32, 64)  # per backbone stage (strides 2, 4, 8)
    head_channels: int = 24

    @property
    def out_stride(self) -> int:
        return 2

    @property
    def cell(self) -> float:
        """Head cell size, m."""
        return self.grid.pillar * self.out_stride

    @property
    def out_n(self) -> int:
        return self.grid.n // self.out_stride

    def to_json(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @staticmethod
    def from_json(d: dict) -> ModelConfig:
        return ModelConfig(
            grid=Grid(**d["grid"]),
            pfn_channels=int(d["pfn_channels"]),
            channels=tuple(int(c) for c in d["channels"]),  # type: ignore[arg-type]
            head_channels=int(d["head_channels"]),
        )


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)
    )


class PillarNet(nn.Module):
    """Pillars of a batch of sweeps -> (heatmap logits (B, 3, m, m), regression (B, 8, m, m))."""

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or ModelConfig()
        g = c.grid
        # Fixed feature scaling (not learned): positions by the sensor range, heights and offsets by ~1 m.
        scale = [
            1 / POSITION_SCALE,
            1 / POSITION_SCALE,
            1 / 2.0,
            1.0,
            1 / g.pillar,
            1 / g.pillar,
            1.0,
            1 / g.pillar,
            1 / g.pillar,
        ]
        self.register_buffer("scale", torch.tensor(scale, dtype=torch.float32), persistent=False)
        self.pfn = nn.Linear(FEATURES, c.pfn_channels, bias=False)
        self.pfn_bn = nn.BatchNorm1d(c.pfn_channels)
        c1, c2, c3 = c.channels
        self.stage1 = nn.Sequential(_conv(c.pfn_channels, c1, 2), _conv(c1, c1))
        self.stage2 = nn.Sequential(_conv(c1, c2, 2), _conv(c2, c2))
        self.stage3 = nn.Sequential(_conv(c2, c3, 2), _conv(c3, c3))
        h = c.head_channels
        self.lat1 = nn.Conv2d(c1, h, 1)
        self.lat2 = nn.Conv2d(c2, h, 1)
        self.lat3 = nn.Conv2d(c3, h, 1)
        self.neck = _conv(h, h)
        self.heatmap = nn.Conv2d(h, len(CLASSES), 1)
        self.regression = nn.Conv2d(h, REG, 1)
        nn.init.constant_(self.heatmap.bias, -2.19)  # prior p = 0.1 (CenterNet)

    def bev(self, features, point_pillar, cells, batch: int, n: int | None = None) -> torch.Tensor:
        """Pillar feature net + scatter: (B, C, n, n) pseudo-image. `cells` index the flattened (B, n, n);
        `n` (default: the config's grid) is the side of the grid the pillars were made on."""
        n = n or self.config.grid.n
        x = torch.relu(self.pfn_bn(self.pfn(features * self.scale)))
        pooled = torch.zeros((len(cells), x.shape[1]), dtype=x.dtype)
        pooled = pooled.scatter_reduce(0, point_pillar[:, None].expand_as(x), x, reduce="amax", include_self=True)
        canvas = torch.zeros((batch * n * n, x.shape[1]), dtype=x.dtype)
        canvas = canvas.index_copy(0, cells, pooled)
        return canvas.view(batch, n, n, -1).permute(0, 3, 1, 2)  # (B, C, iy, ix)

    def forward(self, features, point_pillar, cells, batch: int = 1, n: int | None = None):
        """(heatmap logits (B, 3, n/2, n/2), regression (B, 8, n/2, n/2)); fully convolutional in n."""
        x = self.bev(features, point_pillar, cells, batch, n)
        s1 = self.stage1(x)
        s2 = self.stage2(s1)
        s3 = self.stage3(s2)
        f = self.lat1(s1) + nn.functional.interpolate(self.lat2(s2), scale_factor=2.0, mode="nearest")
        f = f + nn.functional.interpolate(self.lat3(s3), scale_factor=4.0, mode="nearest")
        f = self.neck(f)
        return self.heatmap(f), self.regression(f)


def collate(pillars: list[Pillars], grid: Grid) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Stack the pillars of B sweeps into one batch: features, point -> pillar (batch-wide), flat cells."""
    nn2 = grid.n * grid.n
    feats, pp, cells = [], [], []
    base = 0
    for b, p in enumerate(pillars):
        feats.append(p.features)
        pp.append(p.point_pillar + base)
        cells.append(p.cells + b * nn2)
        base += len(p.cells)
    return (
        torch.from_numpy(np.concatenate(feats) if feats else np.zeros((0, FEATURES), np.float32)),
        torch.from_numpy(np.concatenate(pp) if pp else np.zeros(0, np.int64)),
        torch.from_numpy(np.concatenate(cells) if cells else np.zeros(0, np.int64)),
    )
