"""Network weights on disk without pickle: the state_dict as an .npz of float32 arrays + the architecture as JSON.

Shared by the perception networks (the PillarNet of :mod:`.learned`, the proposal refiner of :mod:`.refine`).
``NAME.npz`` holds one array per state_dict key (saved with ``allow_pickle=False``; integer buffers such as
batch-norm counters are stored as float32 and cast back); ``NAME.json`` holds the family's format tag, the
model's ``config.to_json()`` and free-form training metadata. :func:`load` rebuilds the model from the JSON,
checks that the keys and shapes match the architecture exactly (no missing, no unexpected, no reshaped
tensor) and raises :class:`WeightsError` with a clear message otherwise.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn


class WeightsError(ValueError):
    """Missing, corrupt or mismatching weights."""


@dataclass(frozen=True)
class Family:
    """One kind of network: its format tag, how to build it from its JSON description, how to train it."""

    format: str
    build: Callable[[dict], nn.Module]  # the model (untrained) from its config's to_json()
    trainer: str  # the command that trains the weights (named in the error when they are missing)


def meta_path(path: Path) -> Path:
    return Path(path).with_suffix(".json")


def save(model: nn.Module, path: Path, family: Family, meta: dict | None = None) -> None:
    """Write `path` (.npz) and its .json (format, architecture, `meta`)."""
    path = Path(path)
    arrays = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in model.state_dict().items()}
    with open(path, "wb") as f:
        np.savez(f, allow_pickle=False, **arrays)
    doc = {"format": family.format, "model": model.config.to_json(), "meta": meta or {}}
    meta_path(path).write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")


def load(path: Path, family: Family) -> tuple[nn.Module, dict]:
    """The model (eval mode) from `path` and its .json; its metadata. WeightsError when anything is off."""
    path = Path(path)
    mp = meta_path(path)
    for p in (path, mp):
        if not p.is_file():
            raise WeightsError(
                f"detector weights not found: {p} (train them with `{family.trainer}` or set detector: classical)"
            )
    try:
        doc = json.loads(mp.read_text())
        if doc.get("format") != family.format:
            raise WeightsError(f"{mp}: format {doc.get('format')!r}, expected {family.format!r}")
        model = family.build(doc["model"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, WeightsError):
            raise
        raise WeightsError(f"{mp}: corrupt architecture description ({type(exc).__name__}: {exc})") from exc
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
