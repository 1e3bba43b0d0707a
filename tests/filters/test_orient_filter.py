"""OrientFilter in a real VTK pipeline and ``stelaevis orient`` end to end (no mocks)."""

from __future__ import annotations

import numpy as np
import pytest
from vtkmodules.vtkCommonExecutionModel import vtkTrivialProducer

from stelaevis import synthetic
from stelaevis._core import names
from stelaevis.cli import main
from stelaevis.filters import OrientFilter, run


@pytest.fixture(scope="module")
def slab():
    """40 x 70 mm slab, 12 mm thick, a V-groove on its +z face, lying along x (long axis)."""
    def fn(x, y):
        return -1.5 * np.clip(1.0 - np.abs(y) / 2.5, 0, None) * (np.abs(x) < 20)

    m = synthetic.slab(synthetic.height_field(fn, size=(70.0, 40.0), spacing=1.0), 12.0,
                       back_spacing=3.0)
    m.points = np.asarray(m.points)[:, [0, 2, 1]] * [1, -1, 1]   # groove face now toward -y
    return m


def test_orient_filter_moves_the_mesh_and_records_the_frame(slab):
    src = vtkTrivialProducer()
    src.SetOutput(slab)
    f = OrientFilter()
    f.SetInputConnection(src.GetOutputPort())
    out = run(f)
    rec = names.read_json(out, names.ORIENTATION)
    assert rec["front_source"] == "relief"
    assert np.dot(rec["front"], [0, -1.0, 0]) > 0.999            # the carved face
    assert abs(np.dot(rec["up"], [1.0, 0, 0])) > 0.999            # the 70 mm axis
    P = np.asarray(out.points)
    assert np.ptp(P[:, 1]) == pytest.approx(70.0, abs=0.2)
    # a given front is used as it is
    f.SetFront((0.0, 0.0, 1.0))
    rec = names.read_json(run(f), names.ORIENTATION)
    assert rec["front_source"] == "given" and rec["front"] == pytest.approx([0, 0, 1.0])


def test_orient_cli_writes_the_oriented_mesh(slab, tmp_path):
    import stelaevis

    src = tmp_path / "slab.vtp"
    stelaevis.write(slab, str(src))
    out = tmp_path / "oriented.vtp"
    assert main(["orient", str(src), "-o", str(out), "--units", "mm", "--up=-1,0,0",
                 "--no-progress"]) == 0
    m = stelaevis.read(str(out), units="mm")
    rec = names.read_json(m, names.ORIENTATION)
    assert rec["up_source"] == "given" and rec["up"] == pytest.approx([-1.0, 0, 0])
    assert np.dot(rec["front"], [0, -1.0, 0]) > 0.999
    assert main(["orient", str(src), "-o", str(out), "--units", "mm"]) == 2   # no overwrite
