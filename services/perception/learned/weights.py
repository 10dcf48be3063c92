"""The PillarNet's weights: the shipped file and its family for :mod:`services.perception.npz_weights`."""

from __future__ import annotations

from pathlib import Path

from services.perception.learned.model import ModelConfig, PillarNet
from services.perception.npz_weights import Family, WeightsError, meta_path
from services.perception.npz_weights import load as _load
from services.perception.npz_weights import save as _save

DEFAULT = Path(__file__).with_name("weights.npz")
FORMAT = "paas-pillarnet-npz/1"
FAMILY = Family(FORMAT, lambda d: PillarNet(ModelConfig.from_json(d)), "python -m services.perception.learned.train")

__all__ = ["DEFAULT", "FAMILY", "FORMAT", "WeightsError", "load", "meta_path", "save"]


def save(model: PillarNet, path: Path, meta: dict | None = None) -> None:
    _save(model, path, FAMILY, meta)


def load(path: Path = DEFAULT) -> tuple[PillarNet, dict]:
    return _load(path, FAMILY)  # type: ignore[return-value]
