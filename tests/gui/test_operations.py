"""The GUI operations (stelaevis.gui.operations, presets of stelaevis.registry) agree with the
library they describe (no Qt)."""

from __future__ import annotations

import inspect

import pytest

from stelaevis import registry
from stelaevis._core import names
from stelaevis.gui import operations, services  # no Qt in these modules


@pytest.mark.parametrize("op", operations.OPERATIONS, ids=lambda op: op.id)
def test_every_parameter_is_a_keyword_of_the_function(op):
    fn = operations.resolve(op.function)
    sig = inspect.signature(fn)
    for kw in op.arguments({}):
        assert kw in sig.parameters, f"{op.function} has no keyword {kw!r}"
        assert sig.parameters[kw].kind is inspect.Parameter.KEYWORD_ONLY


@pytest.mark.parametrize("op", operations.OPERATIONS, ids=lambda op: op.id)
def test_every_parameter_has_a_vtk_setter_on_the_filter(op):
    # every filter is part of the product: one that fails to import fails here (the GUI would
    # silently disable it), it is not skipped
    cls = operations.resolve(op.filter)
    by_kw = {kw for kw, _ in cls._parameters.values()}
    for kw in op.arguments({}):
        assert kw in by_kw, f"{cls.__name__} has no parameter for {kw!r}"


@pytest.mark.parametrize("op", operations.OPERATIONS, ids=lambda op: op.id)
def test_defaults_are_valid_and_documented(op):
    assert op.kind in operations.KINDS
    assert op.description and op.label
    documented = {v for k, v in vars(names).items() if k.isupper() and isinstance(v, str)}
    for out in op.outputs:
        assert out in documented or op.kind == "surface", out
    for p in op.params:
        assert p.tooltip, f"{op.id}.{p.name} has no tooltip"
        assert p.validate(p.default) == p.default
        if p.type in ("float", "int") and p.default is not None:
            assert p.minimum <= p.default <= p.maximum


def test_paper_defaults_and_fixed_arguments():
    vo = operations.get("vo")
    assert vo.arguments({}) == {"method": "vo", "radius": 10.0, "samples": None,   # exact
                                "seed": 0}
    assert vo.arguments({"samples": 10})["samples"] == 10       # sampled, from the same form
    assert operations.get("vo_sampled").arguments({}) == {"method": "vo", "radius": 10.0,
                                                          "samples": 16, "seed": 0}
    assert operations.get("vo_paper").defaults()["samples"] == 200
    assert operations.get("vo_exact").id == "vo"          # the 0.1 id of the exact VO
    assert operations.get("ao_sphere").defaults()["samples"] == 200
    gi = operations.get("gi").arguments({})
    assert gi["lights"] == 1024 and gi["light_distance"] == 1e5      # 1024 lights at 100 m


def test_validation_names_the_range():
    vo = operations.get("vo")
    with pytest.raises(ValueError, match="Radius.*below the minimum"):
        vo.arguments({"radius": -1.0})
    with pytest.raises(ValueError, match="unknown parameter"):
        vo.arguments({"radiu": 3.0})
    with pytest.raises(ValueError, match="not one of"):
        operations.get("extract_relief").arguments({"mode": "engraved"})
    with pytest.raises(KeyError, match="known: vo"):
        operations.get("nope")


def test_groups_keep_registry_order():
    g = operations.groups()
    assert list(g) == ["Occlusion", "D.o.R.", "Relief", "Measurement", "Relighting"]
    assert g["Occlusion"][0].id == "vo"


@pytest.mark.parametrize("op", operations.OPERATIONS, ids=lambda op: op.id)
def test_every_operation_is_available_to_the_gui(op):
    """The GUI disables an operation whose filter cannot be imported, with the reason as its
    tooltip: in the product every one must be available."""
    assert services.operation_available(op) == (True, "")


@pytest.mark.parametrize("name", [c.name for c in registry.capabilities()])
def test_every_gui_feature_is_available(name):
    """Likewise for the library pieces behind the GUI's buttons (section, volume, samples...):
    every declared capability resolves."""
    assert services.feature(name) == (True, "")
