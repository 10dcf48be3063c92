"""The refiner's weights: the shipped file and its family for :mod:`services.perception.npz_weights`."""

from __future__ import annotations

from pathlib import Path

from services.perception.npz_weights import Family, WeightsError
from services.perception.npz_weights import load as _load
from services.perception.npz_weights import save as _save
from services.perception.refine.model import Refiner, RefinerConfig

DEFAULT = Path(__file__).with_name("weights.npz")
FORMAT = "paas-refiner-npz/1"
FAMILY = Family(FORMAT, lambda d: Refiner(RefinerConfig.from_json(d)), "python -m services.perception.refine.train")

__all__ = ["DEFAULT", "FAMILY", "FORMAT", "WeightsError", "load", "save"]


def save(model: Refiner, path: Path, meta: dict | None = None) -> None:
    _save(model, path, FAMILY, meta)


def load(path: Path = DEFAULT) -> tuple[Refiner, dict]:
    return _load(path, FAMILY)  # type: ignore[return-value]
