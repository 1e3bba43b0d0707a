"""The four D.o.R. filters in a real VTK pipeline (no mocks)."""

from __future__ import annotations

import numpy as np
import pytest
from vtkmodules.vtkCommonExecutionModel import vtkTrivialProducer

from stelaevis import synthetic
from stelaevis._core import names as N
from stelaevis._core.errors import Cancelled, InvalidParameterError
from stelaevis.filters import (
    CurvatureColoringFilter,
    CurvatureFilter,
    EnhancementFilter,
    ReliefEdgesFilter,
    run,
)


@pytest.fixture(scope="module")
def step():
    return synthetic.smoothed_step(h=1.0, s=1.0, size=12.0, spacing=0.25)


def _source(mesh):
    src = vtkTrivialProducer()
    src.SetOutput(mesh)
    return src


def test_curvature_filter_sphere_and_modified():
    sphere = synthetic.sphere(10.0, spacing=0.5)
    f = CurvatureFilter()
    src = _source(sphere)
    f.SetInputConnection(src.GetOutputPort())
    f.SetMethod("cubic")
    out = run(f)
    assert np.allclose(out[N.MEAN_CURVATURE], 0.1, rtol=0.02)
    assert out[N.CURVATURE_DERIVATIVE].shape == (sphere.n_points, 4)
    t = f.GetMTime()
    f.SetMethod("cubic")
    assert f.GetMTime() == t
    f.SetRadius(2.0)
    assert f.GetMTime() > t and f.GetRadius() == 2.0
    f.SetMethod("bogus")
    with pytest.raises(InvalidParameterError, match="method"):
        run(f)


@pytest.mark.slow
def test_colouring_edges_enhancement_filters(step):
    src = _source(step)
    col = CurvatureColoringFilter()
    col.SetInputConnection(src.GetOutputPort())
    col.SetBaseScale(40.0)
    col.SetColormap("diverging")
    out = run(col)
    assert out[N.RGB].dtype == np.uint8 and out[N.RGB].shape == (step.n_points, 3)
    assert N.PROMINENT_CURVATURE in out.point_data.keys()

    edges = ReliefEdgesFilter()
    edges.SetInputConnection(src.GetOutputPort())
    edges.SetBaseScale(40.0)
    lines = run(edges)
    assert lines.n_lines == 1 and np.abs(np.asarray(lines.points)[:, 0]).max() < 0.25
    assert N.EDGE_STRENGTH in lines.point_data.keys()

    enh = EnhancementFilter()
    enh.SetInputConnection(src.GetOutputPort())
    enh.SetIterations(1)
    enh.BilateralOnlyOn()
    moved = run(enh)
    assert moved.n_points == step.n_points
    assert "enhance_displacement" in moved.point_data.keys()


def test_abort_cancels(step):
    f = CurvatureFilter()
    src = _source(step)
    f.SetInputConnection(src.GetOutputPort())
    f.AbortExecuteOn()
    with pytest.raises(Cancelled):
        run(f)


@pytest.mark.slow
def test_enhancement_filter_flow_time(step):
    """SetFlowTime reaches enhance(): the filter's output equals the direct call."""
    from stelaevis.dor.enhancement import enhance

    src = _source(step)                 # keep the producer alive while the pipeline runs
    enh = EnhancementFilter()
    enh.SetInputConnection(src.GetOutputPort())
    enh.SetBilateralIterations(0)
    enh.SetIterations(2)
    enh.SetFlowTime(0.05)
    assert enh.GetFlowTime() == 0.05
    moved = run(enh)
    direct = enhance(step, bilateral_iterations=0, iterations=2, flow_time=0.05)
    assert np.allclose(np.asarray(moved.points), np.asarray(direct.points))
    longer = enhance(step, bilateral_iterations=0, iterations=2, flow_time=0.2)
    assert not np.allclose(np.asarray(longer.points), np.asarray(direct.points))
