"""The type stub of the generated filter setters cannot go stale (issue 13)."""

from __future__ import annotations

import ast
import inspect
import tomllib
from pathlib import Path

import stelaevis.filters as F
from stelaevis.filters import _stubs
from stelaevis.filters._pipeline import StelaevisAlgorithm

REPO = Path(__file__).resolve().parents[2]


def test_committed_stub_is_what_the_script_writes():
    assert _stubs.STUB == REPO / "filters" / "__init__.pyi"
    assert _stubs.STUB.read_text(encoding="utf-8") == _stubs.render(), (
        "filters/__init__.pyi is out of date: run python -m stelaevis.filters._stubs")
    assert _stubs.main(["--check"]) == 0


def _stub_classes() -> dict[str, set[str]]:
    tree = ast.parse(_stubs.STUB.read_text(encoding="utf-8"))
    return {node.name: {f.name for f in node.body if isinstance(f, ast.FunctionDef)}
            for node in tree.body if isinstance(node, ast.ClassDef)}


def test_stub_declares_every_filter_and_exactly_its_accessors():
    classes = _stub_classes()
    names = [n for n in F.__all__ if n not in ("run", "StelaevisFilterError")]
    assert sorted(classes) == sorted(names)
    for name in names:
        cls = getattr(F, name)
        base = set(dir(StelaevisAlgorithm))
        runtime = {m for m, _ in inspect.getmembers(cls) if m not in base
                   and (m.startswith(("Set", "Get")) or m.endswith(("On", "Off")))}
        assert classes[name] == runtime, (name, classes[name] ^ runtime)


def test_stub_names_exist_at_run_time():
    tree = ast.parse(_stubs.STUB.read_text(encoding="utf-8"))
    exported = [a.asname for node in tree.body if isinstance(node, ast.ImportFrom)
                for a in node.names if a.asname == a.name]   # "import X as X" re-exports
    for name in exported + [n.name for n in tree.body if isinstance(n, ast.ClassDef)]:
        assert getattr(F, name) is not None, name


def test_stub_ships_in_the_wheel():
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "*.pyi" in cfg["package-data"]["stelaevis.filters"]
