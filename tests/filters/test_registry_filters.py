"""Every filter's setters match its capability's declaration (stelaevis.registry)."""

from __future__ import annotations

import pytest

import stelaevis.filters as F
from stelaevis import registry

CAPS = registry.capabilities("vtk_class")


def _other(p):
    """A value different from the parameter's start value."""
    if p.type == "bool":
        return not p.start
    if p.type == "choice":
        return next((c for c in p.choices if c != p.start), "other")
    if p.type == "vector":
        return tuple(float(i + 2) for i in range(p.size or 3))
    if p.type == "int":
        return (p.start or 0) + 1
    if p.type == "float":
        return (p.start or 0.0) + 1.5
    return "other"


def test_every_declared_vtk_class_is_exported():
    assert {c.vtk_class for c in CAPS} <= set(F.__all__)
    assert {"run", "StelaevisFilterError"} <= set(F.__all__)
    with pytest.raises(AttributeError):
        F.NoSuchFilter  # noqa: B018


@pytest.mark.parametrize("cap", CAPS, ids=lambda c: c.vtk_class)
def test_setters_match_the_declaration(cap):
    cls = getattr(F, cap.vtk_class)
    f = cls()
    declared = {p.vtk_name: p for p in cap.filter_params}
    if hasattr(cls, "_parameters"):
        assert cls._parameters == {n: (p.name, p.start) for n, p in declared.items()}
    for vtk_name, p in declared.items():
        assert callable(getattr(f, f"Set{vtk_name}")), vtk_name
        start = getattr(f, f"Get{vtk_name}")()
        if p.name != "path":
            assert start == p.start, (vtk_name, start, p.start)
        if p.type == "bool":
            getattr(f, f"{vtk_name}On")()
            assert getattr(f, f"Get{vtk_name}")() is True
            getattr(f, f"{vtk_name}Off")()
            assert getattr(f, f"Get{vtk_name}")() is False
        # Modified() only on change
        value = "x.ply" if p.name == "path" else _other(p)
        getattr(f, f"Set{vtk_name}")(value)
        t = f.GetMTime()
        getattr(f, f"Set{vtk_name}")(value)
        assert f.GetMTime() == t, vtk_name
        getattr(f, f"Set{vtk_name}")(p.start if p.name != "path" else "y.ply")
        assert f.GetMTime() > t, vtk_name
    if hasattr(f, "parameters"):
        assert set(f.parameters()) == {p.name for p in cap.filter_params}
