"""The package layout: every subpackage folder is listed for setuptools, imports stay light."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _declared():
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    return cfg["packages"], cfg["package-dir"]


def test_every_package_folder_is_declared():
    packages, package_dir = _declared()
    found = set()
    for top, folder in package_dir.items():
        root = REPO / folder
        for init in root.rglob("__init__.py"):
            rel = init.parent.relative_to(root)
            name = ".".join([top, *rel.parts]) if rel.parts else top
            if any(part in {"__pycache__"} for part in rel.parts):
                continue
            found.add(name)
    # a nested package under stelaevis/ that is itself mapped elsewhere is not double counted
    assert found == set(packages), (
        f"packages in pyproject.toml {sorted(packages)} differ from the folders {sorted(found)}"
    )


def test_filters_and_gui_are_not_top_level_names():
    _, package_dir = _declared()
    assert package_dir["stelaevis.filters"] == "filters"
    assert package_dir["stelaevis.gui"] == "gui"
    assert "filters" not in package_dir and "gui" not in package_dir


def test_import_is_light_and_qt_free():
    code = ("import sys, stelaevis; "
            "bad = [m for m in ('PySide6', 'vtkmodules', 'open3d', 'pyvista', 'sklearn') "
            "if m in sys.modules]; print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"import stelaevis pulled in heavy modules: {out.stdout}"


def test_filters_import_without_qt():
    code = ("import sys, stelaevis.filters as f; f.run; "
            "print('PySide6' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_accessor_is_registered_by_entry_point():
    code = ("import pyvista as pv; m = pv.Sphere(); "
            "print(type(m.stelaevis).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "StelaevisAccessor"
