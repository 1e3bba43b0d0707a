"""The app's models are plain Python (no Qt): layers, surfaces, measurements, project files."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis.gui import project
from stelaevis.gui.models import ORIGINAL, Document, Layer, Measurements, Sections, Style


def _doc():
    doc = Document()
    events = []
    doc.subscribe(lambda e, p: events.append(e))
    doc.set_mesh(synthetic.plane(size=10, spacing=1.0), path=None, units="mm")
    return doc, events


def _scalar(doc, surface=ORIGINAL, name="vo"):
    mesh = doc.surface_mesh(surface).copy()
    mesh.point_data[name] = np.arange(mesh.n_points, dtype=float)
    return Layer(id=doc.new_id(), name=name, kind="scalar", operation="vo",
                 params={"radius": 2.0}, array=name, surface=surface, data=mesh)


def test_models_do_not_import_qt():
    import subprocess

    code = ("import sys, stelaevis.gui.models, stelaevis.gui.project, stelaevis.gui.services; "
            "print('PySide6' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_layers_activate_and_combine_with_surfaces():
    doc, events = _doc()
    vo = doc.add_layer(_scalar(doc))
    assert doc.active == vo.id and events[-1] == "active_changed"
    lines = Layer(id=doc.new_id(), name="edges", kind="lines", operation="relief_edges",
                  params={}, data=synthetic.plane(size=2, spacing=1.0))
    doc.add_layer(lines)
    assert doc.active == vo.id                       # lines are drawn on top, not activated
    assert doc.lines_on() == [lines]
    doc.set_visible(lines.id, False)
    assert doc.lines_on() == []
    enhanced = Layer(id=doc.new_id(), name="enhanced", kind="surface", operation="enhance",
                     params={}, data=doc.mesh.copy())
    doc.add_layer(enhanced)
    assert doc.active_surface == enhanced.id and doc.active is None
    col = doc.add_layer(_scalar(doc, surface=enhanced.id, name="curvature_color"))
    assert doc.active == col.id and doc.surface_mesh() is enhanced.data
    doc.set_active(vo.id)                            # back to the original surface
    assert doc.active_surface == ORIGINAL
    doc.remove_layer(enhanced.id)                    # removes what was computed on it
    assert [x.id for x in doc.layers] == [vo.id, lines.id]
    with pytest.raises(ValueError):
        doc.set_active(lines.id)


def test_one_mesh_context_per_open_surface():
    import weakref

    from stelaevis._core.context import context_of

    doc, _ = _doc()
    ctx = doc.context()
    assert doc.context(ORIGINAL) is ctx and ctx.n_points == doc.mesh.n_points
    assert context_of(doc.mesh.copy()) is ctx       # the library finds it by the geometry
    vo = doc.add_layer(_scalar(doc))
    assert doc.context() is ctx and doc.context(vo.surface) is ctx
    smooth = doc.mesh.copy()
    smooth.points = smooth.points * 1.01
    enhanced = doc.add_layer(Layer(id=doc.new_id(), name="enhanced", kind="surface",
                                   operation="enhance", params={}, data=smooth))
    other = doc.context()
    assert other is not ctx and doc.context(enhanced.id) is other
    gone = weakref.ref(other)
    del other
    doc.remove_layer(enhanced.id)                   # its context goes with it
    assert gone() is None and doc.context() is ctx
    gone = weakref.ref(ctx)
    del ctx
    doc.close()
    assert gone() is None


def test_style_changes_are_observed():
    doc, events = _doc()
    vo = doc.add_layer(_scalar(doc))
    doc.set_style(vo.id, clip=[0.05, 0.95], invert=True, cmap="bone")
    assert vo.style == Style(cmap="bone", clip=(0.05, 0.95), invert=True)
    assert events[-1] == "layer_changed"
    with pytest.raises(AttributeError):
        doc.set_style(vo.id, colour="red")


def test_measurement_picks_keep_the_last_two():
    m = Measurements()
    for p in ((0, 0, 0), (1, 0, 0), (2, 0, 0)):
        m.add_pick(p)
    assert m.picks == [(1.0, 0.0, 0.0), (2.0, 0.0, 0.0)]


def test_project_round_trip_with_layer_cache(tmp_path):
    import stelaevis
    from stelaevis.measure.measurements import Measurement

    path = tmp_path / "p.ply"
    stelaevis.write(synthetic.plane(size=10, spacing=1.0), str(path))
    doc, _ = _doc()
    doc.path = str(path)
    vo = doc.add_layer(_scalar(doc))
    doc.set_style(vo.id, cmap="bone")
    meas, sections = Measurements(), Sections()
    meas.add(Measurement("euclidean_distance", 3.0, "mm", "straight line"), {"segment": [[0] * 3,
                                                                                        [3, 0, 0]]})
    out = project.save(tmp_path / "w.stelaevis.json", doc, meas, sections, {"azimuth": 10.0})
    data = json.loads(out.read_text())
    assert data["mesh"]["relative_path"] == "p.ply"
    assert data["layers"][0]["style"]["cmap"] == "bone"
    assert (tmp_path / "w.layers" / f"{vo.id}.vtp").exists()
    back = project.load(out)
    assert back["mesh"]["resolved_path"] == str(path)
    layers = project.restore_layers(back, Document())
    np.testing.assert_array_equal(layers[0].data.point_data["vo"], vo.data.point_data["vo"])
    assert back["measurements"][0]["value"] == 3.0 and back["light"] == {"azimuth": 10.0}


def test_project_load_refuses_other_json(tmp_path):
    from stelaevis._core.errors import MeshFileError

    f = tmp_path / "x.json"
    f.write_text('{"hello": 1}')
    with pytest.raises(MeshFileError, match="not a stelaevis project"):
        project.load(f)


@pytest.mark.slow
def test_command_line_help():
    import subprocess

    out = subprocess.run([sys.executable, "-m", "stelaevis.gui.app", "--help"],
                         capture_output=True, text=True, check=True)
    assert "stelaevis-gui" in out.stdout and "--units" in out.stdout
