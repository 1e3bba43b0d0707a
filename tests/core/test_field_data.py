"""Field data: every key stelaevis writes is a constant of stelaevis._core.names, read through
one reader per kind (issue 13). The source holds no string-literal key outside names.py."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pyvista as pv

from stelaevis._core import names as N

ROOT = Path(__file__).resolve().parents[2]
SOURCES = [p for d in ("stelaevis", "filters", "gui") for p in (ROOT / d).rglob("*.py")
           if p != ROOT / "stelaevis" / "_core" / "names.py"]


def _is_field_data(node) -> bool:
    """``x.field_data`` or ``x.field_data.keys()``."""
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
            and node.func.attr == "keys":
        node = node.func.value
    return isinstance(node, ast.Attribute) and node.attr == "field_data"


def _literal(node) -> bool:
    return isinstance(node, ast.Constant) and isinstance(node.value, str)


def test_no_literal_field_data_key_outside_names():
    found = []
    for path in SOURCES:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            bad = None
            if isinstance(node, ast.Subscript) and _is_field_data(node.value) \
                    and _literal(node.slice):
                bad = node.slice.value
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and node.func.attr in ("pop", "get", "setdefault") \
                    and _is_field_data(node.func.value) and node.args \
                    and _literal(node.args[0]):
                bad = node.args[0].value
            elif isinstance(node, ast.Compare) and _literal(node.left) \
                    and any(_is_field_data(c) for c in node.comparators):
                bad = node.left.value
            if bad is not None:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {bad!r}")
    assert not found, "field-data keys as string literals (use stelaevis._core.names):\n" + \
        "\n".join(found)


def test_the_checker_finds_a_planted_literal():
    tree = ast.parse('m.field_data["x"] = 1\nm.field_data.pop("y")\n"z" in m.field_data.keys()')
    kinds = [type(n).__name__ for n in ast.walk(tree)
             if (isinstance(n, ast.Subscript) and _is_field_data(n.value))
             or (isinstance(n, ast.Compare) and any(_is_field_data(c) for c in n.comparators))
             or (isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
                 and n.func.attr == "pop" and _is_field_data(n.func.value))]
    assert sorted(kinds) == ["Call", "Compare", "Subscript"]


def test_readers_one_per_kind():
    m = pv.PolyData(np.zeros((3, 3)))
    N.write_json(m, N.RELIEF_INFO, {"a": [1, 2]})
    m.field_data[N.LINES_KIND] = np.array(["relief"])
    m.field_data[N.LINES_THRESHOLD] = [0.25]
    m.field_data[N.AXIS_POINT] = np.array([1.0, 2.0, 3.0])
    assert N.read_json(m, N.RELIEF_INFO) == {"a": [1, 2]}
    assert N.read_text(m, N.LINES_KIND) == "relief"
    assert N.read_number(m, N.LINES_THRESHOLD) == 0.25
    assert np.array_equal(N.read_array(m, N.AXIS_POINT), [1.0, 2.0, 3.0])
    for read in (N.read_json, N.read_text, N.read_number, N.read_array):
        assert read(m, "missing") is None and read(m, "missing", "d") == "d"
        assert read(object(), N.LINES_KIND) is None          # no field data at all
    m.field_data[N.HISTORY] = np.array(["not json"])
    assert N.read_json(m, N.HISTORY, []) == []


def test_field_data_keys_are_unique_strings():
    import stelaevis._core.names as mod

    consts = {k: v for k, v in vars(mod).items() if k.isupper() and not k.startswith("_")}
    assert all(isinstance(v, str) for v in consts.values())
    values = list(consts.values())
    dupes = {v for v in values if values.count(v) > 1}
    assert not dupes, dupes
