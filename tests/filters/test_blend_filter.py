"""BlendFilter (generated from the blend declaration) in a real VTK pipeline."""

from __future__ import annotations

import numpy as np
import pyvista as pv

from stelaevis import synthetic as S
from stelaevis._core import names as N
from stelaevis.filters import BlendFilter, run


def test_blend_filter_runs_the_stack():
    mesh = S.plane(size=20.0, spacing=1.0)
    mesh.point_data["a"] = np.linspace(0, 1, mesh.n_points)
    f = BlendFilter()
    f.SetInputDataObject(mesh)
    f.SetLayers("a:screen:100:0:1,a:normal:100:0:1")
    f.SetRadius(3.0)
    out = pv.wrap(run(f))
    a = np.asarray(mesh.point_data["a"])
    assert np.allclose(out.point_data[N.BLEND], 1 - (1 - a) ** 2, atol=1e-6)
    assert f.GetLayers() == "a:screen:100:0:1,a:normal:100:0:1"
