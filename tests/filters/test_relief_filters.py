"""ReliefExtractionFilter and SherdAxisFilter in a real VTK pipeline (no mocks)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from vtkmodules.vtkCommonExecutionModel import vtkTrivialProducer

from stelaevis import synthetic
from stelaevis._core import names as N
from stelaevis._core.errors import Cancelled, IllPosedError
from stelaevis.filters import ReliefExtractionFilter, SherdAxisFilter, run
from stelaevis.relief import extraction as relief


def _source(mesh):
    src = vtkTrivialProducer()
    src.SetOutput(mesh)
    return src


def _sherd():
    spec = importlib.util.spec_from_file_location(
        "_sherd_fixture", Path(__file__).resolve().parents[1] / "core" / "test_axis.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("_sherd_fixture", mod)
    spec.loader.exec_module(mod)
    return mod.vase_sherd(arc=0.3, seed=8, spacing=1.2)


@pytest.mark.slow
def test_relief_filter_pipeline_and_modified():
    sq = synthetic.raised_square(side=10.0, size=30.0, spacing=0.5)
    f = ReliefExtractionFilter()
    src = _source(sq)  # keep the producer alive
    f.SetInputConnection(src.GetOutputPort())
    f.SetBaseScale(4.0)
    out = run(f)
    assert out.point_data[N.RELIEF_MASK].sum() > 0
    assert relief.relief_table(out)[0]["area_mm2"] == pytest.approx(100.0, rel=0.1)
    t = f.GetMTime()
    f.SetBaseScale(4.0)
    assert f.GetMTime() == t            # same value: no re-execution
    f.SetMode("sunken")
    assert f.GetMTime() > t
    out2 = run(f)
    assert relief.relief_info(out2)["kind"] == "sunken"
    assert f.GetMode() == "sunken"


def test_relief_filter_abort():
    sq = synthetic.raised_square(side=10.0, size=30.0, spacing=0.5)
    f = ReliefExtractionFilter()
    src = _source(sq)  # keep the producer alive
    f.SetInputConnection(src.GetOutputPort())
    f.SetBaseScale(4.0)
    f.AbortExecuteOn()
    with pytest.raises(Cancelled):
        run(f)


def test_sherd_axis_filter():
    m, p, d = _sherd()
    f = SherdAxisFilter()
    src = _source(m)  # keep the producer alive
    f.SetInputConnection(src.GetOutputPort())
    out = run(f)
    np.testing.assert_allclose(out.field_data["axis_direction"], [0, 0, 1])
    T = out.field_data["axis_transform"].reshape(4, 4)
    assert (T[:3, :3] @ d)[2] > np.cos(np.radians(0.5))


def test_sherd_axis_filter_raises_ill_posed():
    f = SherdAxisFilter()
    src = _source(synthetic.plane(size=40.0, spacing=1.0))  # keep the producer alive
    f.SetInputConnection(src.GetOutputPort())
    with pytest.raises(IllPosedError):
        run(f)


@pytest.mark.slow
def test_relief_filter_takes_the_operation_registry_parameters():
    # the GUI sets the filter's VTK setters from the registry's operation parameters
    from stelaevis import registry

    op = registry.operation("extract_relief")
    f = ReliefExtractionFilter()
    by_kw = {kw: vtk for vtk, (kw, _) in ReliefExtractionFilter._parameters.items()}
    for kw, value in op.arguments({"base_scale": 4.0, "mode": "raised"}).items():
        getattr(f, f"Set{by_kw[kw]}")(value)
    sq = synthetic.raised_square(side=10.0, size=30.0, spacing=0.5)
    src = _source(sq)  # keep the producer alive
    f.SetInputConnection(src.GetOutputPort())
    out = run(f)
    info = relief.relief_info(out)
    assert info["base_scale_mm"] == 4.0 and info["kind"] == "raised"
