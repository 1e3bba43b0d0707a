"""Every writer refuses an existing file unless ``overwrite=True`` (issue 13): one default
across stelaevis.write, the line drawings, sections, rasters, tables and profiles; the error
names the file and the fix, and the file is left untouched."""

from __future__ import annotations

import inspect
import os

import numpy as np
import pytest
import pyvista as pv

from stelaevis import synthetic as syn
from stelaevis._core import names as N
from stelaevis._core.errors import MeshFileError


def _line():
    pts = np.c_[np.linspace(0, 50, 11), np.zeros(11), np.zeros(11)]
    line = pv.PolyData(pts, lines=np.r_[11, np.arange(11)])
    line.point_data[N.EDGE_STRENGTH] = np.ones(11)
    return line


def _section():
    from stelaevis.measure.section import cross_section

    return cross_section(syn.plane(size=10.0, spacing=1.0), origin=(0, 0, 0), normal=(1, 0, 0))


def _writers():
    from stelaevis import documents
    from stelaevis.dor import lines_to_svg, write_lines
    from stelaevis.io import write
    from stelaevis.measure import Measurement, save_measurements
    from stelaevis.relief import write_relief_table

    line, sec = _line(), _section()
    mesh = syn.plane(size=10.0, spacing=1.0)
    rec = Measurement("volume", 1.0, "mm^3", "test")
    return {
        "write.ply": lambda p, **kw: write(mesh, p, **kw),
        "write_lines.vtp": lambda p, **kw: write_lines(line, p, **kw),
        "write_lines.obj": lambda p, **kw: write_lines(line, p, **kw),
        "lines_to_svg.svg": lambda p, **kw: lines_to_svg(line, p, view=[0, 0, -1], **kw),
        "drawing_svg.svg": lambda p, **kw: documents.drawing_svg(line, p, **kw),
        "save.csv": lambda p, **kw: sec.save(p, **kw),
        "save.svg": lambda p, **kw: sec.save(p, **kw),
        "save.dxf": lambda p, **kw: sec.save(p, **kw),
        "save.png": lambda p, **kw: sec.save(p, **kw),
        "plot_profile.png": lambda p, **kw: documents.plot_profile(sec, p, **kw),
        "table.csv": lambda p, **kw: write_relief_table([], p, **kw),
        "table.json": lambda p, **kw: documents.write_table([{"a": 1}], p, columns=["a"], **kw),
        "measurements.json": lambda p, **kw: save_measurements([rec], p, **kw),
        "measurements.csv": lambda p, **kw: save_measurements([rec], p, **kw),
        "sherd.csv": lambda p, **kw: documents.write_sherd_profile(
            [np.array([[1.0, 0.0], [2.0, 1.0], [2.5, 2.0]])], p, **kw),
    }


@pytest.mark.parametrize("name", sorted(_writers()))
def test_writer_refuses_an_existing_file(tmp_path, name):
    path = tmp_path / name
    path.write_text("keep me")
    write = _writers()[name]
    with pytest.raises(MeshFileError, match=r"already exists.*overwrite=True") as err:
        write(path)
    assert err.value.path == os.fspath(path)
    assert path.read_text() == "keep me"
    write(path, overwrite=True)
    assert path.read_bytes() != b"keep me"


def test_raster_refuses_any_existing_file_before_writing(tmp_path):
    from stelaevis.measure.projection import project

    r = project(syn.plane(size=10.0, spacing=0.5), pixel=0.5, sides=[],
                directions=[(0, 0, -1)], up=(0, 1, 0))[0]
    paths = r.save(tmp_path, "sq")
    os.remove(paths[0])
    with pytest.raises(MeshFileError, match="already exists"):
        r.save(tmp_path, "sq")
    assert not os.path.exists(paths[0])                 # nothing written
    assert r.save(tmp_path, "sq", overwrite=True) == paths
    with pytest.raises(MeshFileError, match="already exists"):
        r.save(tmp_path / "sq_dir0.json")


def test_every_public_writer_defaults_to_no_overwrite():
    import stelaevis
    from stelaevis import registry

    for cap in registry.capabilities():
        if any(p.name == "overwrite" for p in cap.params):
            assert cap.param("overwrite").default is False, cap.name
    for fn in (stelaevis.documents.save_raster, stelaevis.measure.Raster.save,
               stelaevis.measure.Section.save, stelaevis.relief.write_profile,
               stelaevis.samples.write_sample):
        assert inspect.signature(fn).parameters["overwrite"].default is False, fn
