"""The installed package (the Docker image runs `pip install .`, not an editable install) carries every
shipped data file the services load at start: weights and their metadata."""

from __future__ import annotations

import fnmatch
import pathlib
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _package_data() -> dict[str, list[str]]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]


def _covered(path: pathlib.Path, data: dict[str, list[str]]) -> bool:
    rel = path.relative_to(ROOT)
    for package, globs in data.items():
        base = pathlib.Path(*package.split("."))
        if base in rel.parents:
            inner = rel.relative_to(base).as_posix()
            if any(fnmatch.fnmatch(inner, g) for g in globs):
                return True
    return False


def test_every_shipped_weights_file_is_package_data():
    data = _package_data()
    shipped = [
        p
        for p in (ROOT / "services").rglob("*")
        if p.suffix in (".npz", ".json") and "weights" in p.name + str(p.parent)
    ]
    assert len(shipped) >= 6, "the lights, learned and refine weights (npz + json each)"
    missing = [str(p.relative_to(ROOT)) for p in shipped if not _covered(p, data)]
    assert not missing, f"add to [tool.setuptools.package-data]: {missing}"


def test_the_check_sees_a_missing_entry():
    data = {k: v for k, v in _package_data().items() if k != "services.perception.refine"}
    assert not _covered(ROOT / "services/perception/refine/weights.npz", data)
