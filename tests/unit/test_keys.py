"""Key expressions live only in schemas/keys.py; the dependency-free example mirrors the one it needs."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

from schemas import keys

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "plan_client.py"
ALLOWED = {REPO / "schemas" / "keys.py", EXAMPLE}
SCANNED = ("paas", "schemas", "services", "tests", "examples")


def _load_example():
    spec = importlib.util.spec_from_file_location("plan_client_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_key_mirrors_the_registry():
    assert _load_example().PLAN_KEY == keys.PLANNER_PLAN


def test_example_imports_only_zenoh_msgpack_and_the_standard_library():
    import sys

    tree = ast.parse(EXAMPLE.read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            imported.add(node.module.split(".")[0])
    third_party = {name for name in imported if name not in sys.stdlib_module_names and name != "__future__"}
    assert third_party == {"zenoh", "msgpack"}


def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            ids.add(id(node.value))  # attribute docstrings
    return ids


def test_no_key_literal_outside_the_registry():
    root = f"{keys.ROOT}/"
    offenders = []
    for top in SCANNED:
        for path in sorted((REPO / top).rglob("*.py")):
            if path in ALLOWED:
                continue
            tree = ast.parse(path.read_text(), filename=str(path))
            docs = _docstrings(tree)
            for node in ast.walk(tree):
                if (
                    isinstance(node, ast.Constant)
                    and isinstance(node.value, str)
                    and id(node) not in docs
                    and node.value.startswith(root)
                ):
                    offenders.append(f"{path.relative_to(REPO)}:{node.lineno}: {node.value!r}")
    assert not offenders, "key expressions belong in schemas/keys.py:\n" + "\n".join(offenders)
