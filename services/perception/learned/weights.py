"""Weights on disk without pickle: the state_dict as an .npz of float32 arrays + the architecture as JSON.

``weights.npz`` holds one array per state_dict key (saved with ``allow_pickle=False``; integer buffers
such as batch-norm counters are stored as float32 and cast back); ``weights.json`` holds
:meth:`ModelConfig.to_json` and free-form training metadata. :func:`load` rebuilds the model from the
JSON, checks that the keys and shapes match the architecture exactly (no missing, no unexpected, no
reshaped tensor) and raises :class:`WeightsError` with a clear message otherwise.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import torch

from services.perception.learned.model import ModelConfig, PillarNet

DEFAULT = Path(__file__).with_name("weights.npz")
FORMAT = "paas-pillarnet-npz/1"


class WeightsError(ValueError):
    """Missing, corrupt or mismatching weights."""


def meta_path(path: Path) -> Path:
    return Path(path).with_suffix(".json")


def save(model: PillarNet, path: Path, meta: dict | None = None) -> None:
    """Write `path` (.npz) and its .json (architecture + `meta`)."""
    path = Path(path)
    arrays = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in model.state_dict().items()}
    with open(path, "wb") as f:
        np.savez(f, allow_pickle=False, **arrays)
    doc = {"format": FORMAT, "model": model.config.to_json(), "meta": meta or {}}
    meta_path(path).write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")


def load(path: Path = DEFAULT) -> tuple[PillarNet, dict]:
    """The model (eval mode) from `path` and its .json; its metadata. WeightsError when anything is off."""
    path = Path(path)
    mp = meta_path(path)
    for p in (path, mp):
        if not p.is_file():
            raise WeightsError(
                f"learned detector weights not found: {p} (train them with `python -m services.perception.learned.train`"
                " or set detector: classical)"
            )
    try:
        doc = json.loads(mp.read_text())
        if doc.get("format") != FORMAT:
            raise WeightsError(f"{mp}: format {doc.get('format')!r}, expected {FORMAT!r}")
        config = ModelConfig.from_json(doc["model"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, WeightsError):
            raise
        raise WeightsError(f"{mp}: corrupt architecture description ({type(exc).__name__}: {exc})") from exc
    model = PillarNet(config)
    expected = model.state_dict()
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise WeightsError(f"{path}: not a readable .npz ({type(exc).__name__}: {exc})") from exc
    missing = sorted(set(expected) - set(arrays))
    unexpected = sorted(set(arrays) - set(expected))
    if missing or unexpected:
        raise WeightsError(f"{path}: missing keys {missing[:5]}, unexpected keys {unexpected[:5]}")
    state = {}
    for k, ref in expected.items():
        a = arrays[k]
        if tuple(a.shape) != tuple(ref.shape):
            raise WeightsError(f"{path}: {k} has shape {tuple(a.shape)}, the architecture needs {tuple(ref.shape)}")
        if a.dtype != np.float32 or not np.all(np.isfinite(a)):
            raise WeightsError(f"{path}: {k} is not a finite float32 array")
        state[k] = torch.from_numpy(a.copy()).to(ref.dtype)
    model.load_state_dict(state, strict=True)
    model.eval()
    return model, doc.get("meta", {})
