"""Processing ▸ Occlusion ▸ Blend: the VAT preset and a stack of layers computed before."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic

pytestmark = pytest.mark.gui


def test_blend_layers_reads_the_layers_computed_so_far(window, qtbot, idle, no_errors):
    from stelaevis.gui import operations

    groove = synthetic.v_groove(w=4.0, d=1.0, length=16.0, size=24.0, spacing=0.5)
    window.ctrl.open_mesh(groove, path=None)
    idle(window)
    window.ctrl.run_operation("vo", {"radius": 3.0, "samples": 8})
    idle(window)
    op = operations.get("blend_layers")
    assert [p.name for p in op.params] == ["layers", "radius"]
    stack = "vo:multiply:100:0.2:1,vo:normal:100:0.2:1"
    window.ctrl.run_operation("blend_layers", {"layers": stack, "radius": 3.0})
    idle(window)
    no_errors(window)
    lay = window.ctrl.doc.layer(window.ctrl.doc.active)
    assert lay.array == "blend" and lay.style.clip == (0.0, 1.0)   # shown as it is
    b = np.asarray(lay.data.point_data["blend"])
    vo = [la for la in window.ctrl.doc.layers if la.array == "vo"][0]
    t = np.clip((np.asarray(vo.data.point_data["vo"]) - 0.2) / 0.8, 0, 1)
    assert np.allclose(b, t * t, atol=1e-5)          # multiply of the layer with itself
    window.ctrl.run_operation("blend_vat", {"radius": 3.0})
    idle(window)
    no_errors(window)
    P = np.asarray(groove.points)
    v = np.asarray(window.ctrl.doc.layer(window.ctrl.doc.active).data.point_data["blend"])
    floor, flat = np.abs(P[:, 0]) < 0.5, np.abs(P[:, 0]) > 6
    inner = np.abs(P[:, 1]) < 4
    assert v[floor & inner].mean() < v[flat & inner].mean() - 0.2   # the groove is dark
