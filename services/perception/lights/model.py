"""The traffic-light state classifier: a small CNN over the housing crop, and its pickle-free weights.

Architecture (`LightNet`): the ROI crop resized to H x W (default 32 x 16, RGB in [0, 1]) goes through
three blocks of 3x3 convolution + ReLU + 2x2 max-pooling (8, 16, 32 channels by default), a flatten and
one linear layer to the class logits (red, yellow, green, off). About 7 k parameters: the task is colour
and position of one lit disc, so a tiny network suffices and runs in well under a millisecond.

Weights on disk (no pickle anywhere): `<name>.npz` holds the `state_dict` as float32 arrays
(`numpy.savez`, read back with `allow_pickle=False`) and `<name>.json` the architecture config and the
training record. :func:`load` checks the config, that the arrays' names and shapes are exactly the
model's, and loads them with `load_state_dict(strict=True)`; a missing or mismatched file raises
:class:`WeightsError` with a clear message.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

ARCH = "lightnet-v1"
CLASSES = ("red", "yellow", "green", "off")
WEIGHTS = Path(__file__).with_name("weights") / "lightnet"
"""The shipped weights: lightnet.npz + lightnet.json."""


class WeightsError(RuntimeError):
    """The weights files are missing or do not match the architecture."""


@dataclass(frozen=True)
class LightNetConfig:
    arch: str = ARCH
    input_h: int = 32
    input_w: int = 16
    channels: tuple[int, ...] = (8, 16, 32)
    classes: tuple[str, ...] = CLASSES
    train: dict = field(default_factory=dict)

    def validate(self) -> None:
        if self.arch != ARCH:
            raise WeightsError(f"architecture {self.arch!r} is not {ARCH!r}")
        k = 2 ** len(self.channels)
        if self.input_h % k or self.input_w % k or not self.channels:
            raise WeightsError(f"input {self.input_h}x{self.input_w} must be divisible by {k}")
        if tuple(self.classes) != CLASSES:
            raise WeightsError(f"classes {list(self.classes)} are not {list(CLASSES)}")


class LightNet(nn.Module):
    """Conv(3x3)-ReLU-MaxPool x len(channels), then Linear -> len(classes) logits. Input (N, 3, H, W)."""

    def __init__(self, config: LightNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or LightNetConfig()
        self.config.validate()
        c = self.config
        layers: list[nn.Module] = []
        cin = 3
        for cout in c.channels:
            layers += [nn.Conv2d(cin, cout, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2)]
            cin = cout
        self.features = nn.Sequential(*layers)
        k = 2 ** len(c.channels)
        self.head = nn.Linear(cin * (c.input_h // k) * (c.input_w // k), len(c.classes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(torch.flatten(self.features(x), 1))


def save(model: LightNet, stem: Path) -> tuple[Path, Path]:
    """Write `<stem>.npz` (float32 state_dict) and `<stem>.json` (config)."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in model.state_dict().items()}
    npz, js = stem.with_suffix(".npz"), stem.with_suffix(".json")
    np.savez(npz, **arrays)
    cfg = asdict(model.config)
    cfg["channels"] = list(cfg["channels"])
    cfg["classes"] = list(cfg["classes"])
    js.write_text(json.dumps(cfg, indent=2, sort_keys=True) + "\n")
    return npz, js


def load(stem: Path = WEIGHTS) -> LightNet:
    """The LightNet of `<stem>.json` with the weights of `<stem>.npz` (strict; see module doc), in eval mode."""
    stem = Path(stem)
    npz, js = stem.with_suffix(".npz"), stem.with_suffix(".json")
    for p in (npz, js):
        if not p.is_file():
            raise WeightsError(
                f"traffic-light weights file {p} is missing (train: python -m services.perception.lights.train)"
            )
    try:
        raw = json.loads(js.read_text())
        cfg = LightNetConfig(
            arch=raw["arch"],
            input_h=int(raw["input_h"]),
            input_w=int(raw["input_w"]),
            channels=tuple(int(c) for c in raw["channels"]),
            classes=tuple(raw["classes"]),
            train=dict(raw.get("train", {})),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise WeightsError(f"{js}: bad architecture config ({exc})") from None
    model = LightNet(cfg)
    expected = model.state_dict()
    try:
        with np.load(npz, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise WeightsError(f"{npz}: not a readable npz ({exc})") from None
    if set(arrays) != set(expected):
        raise WeightsError(
            f"{npz}: tensors {sorted(set(arrays) ^ set(expected))} missing or unexpected for {cfg.arch} {cfg.channels}"
        )
    state = {}
    for k, ref in expected.items():
        a = arrays[k]
        if a.dtype != np.float32 or tuple(a.shape) != tuple(ref.shape):
            raise WeightsError(f"{npz}: {k} is {a.dtype} {a.shape}, expected float32 {tuple(ref.shape)}")
        state[k] = torch.from_numpy(a.copy())
    model.load_state_dict(state, strict=True)
    model.eval()
    return model
