"""``CrossSectionFilter`` and ``ProjectionFilter``: sections and orthographic views in a pipeline.

No maths here: each filter wraps its input with PyVista, calls the library function
(:func:`stelaevis.measure.section.cross_section`, :func:`stelaevis.measure.project`) and
shallow-copies the result. Their parameters (setters) come from the declarations in
:mod:`stelaevis.capabilities`. Example::

    from stelaevis.filters import CrossSectionFilter, ProjectionFilter, run
    cut = CrossSectionFilter()
    cut.SetInputConnection(reader.GetOutputPort())
    cut.SetOrigin((0.0, 0.0, 10.0)); cut.SetNormal((0.0, 0.0, 1.0))
    lines = run(cut)   # polylines with point arrays section_u / section_v (mm)

    proj = ProjectionFilter()
    proj.SetInputConnection(reader.GetOutputPort())
    proj.SetPixel(0.5); proj.SetSides("four"); proj.SetLayer("vo")
    views = run(proj, port=1)   # MultiBlock of ImageData named "front", "back", ...
    views["front"]["dem"]       # mm toward the viewer; views["front"]["vo"], ["mask"], ...
"""

from __future__ import annotations

import json

import numpy as np

from stelaevis._core import names as N
from stelaevis.filters._generated import CapabilityFilter
from stelaevis.measure.projection import project
from stelaevis.measure.section import cross_section


class CrossSectionFilter(CapabilityFilter, capability="cross_section"):
    """vtkPolyData (surface) → vtkPolyData (ordered polylines of the plane cut).

    Setters: ``SetOrigin`` (mm, (0, 0, 0)), ``SetNormal`` ((0, 0, 1)), ``SetUp`` (None: +z, or
    +y for a horizontal plane). Output point arrays ``section_u``, ``section_v``: the in-plane
    coordinates in mm (profile at true scale). The last :class:`~stelaevis.measure.Section` is
    kept as ``filter.section`` (relief profile, CSV/SVG/DXF exports).
    """

    def __init__(self):
        super().__init__()
        self.section = None

    def compute(self, mesh):
        """Cut the input mesh; the section is kept as ``self.section``."""
        self.section = None
        self.section = cross_section(mesh, progress=self._progress, **self.parameters())
        return self.section.to_polydata()


class ProjectionFilter(CapabilityFilter, capability="project"):
    """vtkPolyData → port 0.

    The input passed through unchanged; port 1: its orthographic rasters
    (:func:`stelaevis.measure.project`) as a ``vtkMultiBlockDataSet`` of ``vtkImageData``, one block
    per view, named by its side ("front", …, then "dir0", … for ``SetDirections``).

    Each image is in its projection frame (mm): x along the image right ``a_u``, y along the
    image up ``a_v``, measured from the frame centre; dimensions (W, H, 1), spacing = the pixel
    size. Its point (i, j) is the centre of raster pixel (row H − 1 − j, column i), so the origin
    is (u0 + pixel/2, v0 − (H − 1/2)·pixel, 0). Point arrays: ``dem`` (float32 mm toward the
    viewer, NaN off the object; the active scalars), ``mask`` (uint8 0/1), ``face`` (int32 hit
    face, −1), ``incidence`` (float32) and each projected layer under its own name. Field data:
    ``side``, ``center`` and ``axes`` (rows a_u, a_v, d: 3-D point = center + x·a_u + y·a_v −
    dem·d) and ``sidecar`` (the JSON of :meth:`~stelaevis.measure.Raster.sidecar`).

    ``filter.rasters`` keeps the same rasters as :class:`~stelaevis.measure.Raster` objects
    (``filter.rasters[0].save(folder)`` writes them), from the same computation.

    Setters: ``SetPixel`` (mm/pixel, 0.5), ``SetSides`` ("four"), ``SetDirections`` (None),
    ``SetLayer`` (None or point-array name(s)), ``SetMarginPx`` (2), ``SetUp``, ``SetFront``.
    """

    _output_types = ("vtkPolyData", "vtkMultiBlockDataSet")

    def __init__(self):
        super().__init__()
        self.rasters = []

    def compute(self, mesh):
        """Project the input mesh; returns it (port 0) and the rasters (port 1)."""
        self.rasters = []
        self.rasters = project(mesh, progress=self._progress, **self.parameters())
        return mesh, _raster_blocks(self.rasters)


def _raster_image(r):
    """One :class:`~stelaevis.measure.Raster` as a ``pyvista.ImageData`` (layout above)."""
    import pyvista as pv

    H, W = r.shape
    p = float(r.pixel)
    img = pv.ImageData(dimensions=(W, H, 1), spacing=(p, p, p),
                       origin=(r.u0 + 0.5 * p, r.v0 - (H - 0.5) * p, 0.0))

    def points(a):  # raster rows run downward, VTK's j upward; x varies fastest in both
        a = np.flipud(np.asarray(a))
        return np.ascontiguousarray(a.reshape((H * W,) + a.shape[2:]))

    img.point_data[N.RASTER_DEM] = points(r.dem)
    img.point_data[N.RASTER_MASK] = points(r.mask).astype(np.uint8)
    if r.face is not None:
        img.point_data[N.RASTER_FACE] = points(r.face)
    if r.incidence is not None:
        img.point_data[N.RASTER_INCIDENCE] = points(r.incidence)
    for name, arr in r.layers.items():
        img.point_data[name] = points(arr)
    img.point_data.active_scalars_name = N.RASTER_DEM
    img.field_data[N.RASTER_SIDE] = [r.side]
    img.field_data[N.RASTER_CENTER] = np.asarray(r.center, dtype=np.float64).reshape(1, 3)
    img.field_data[N.RASTER_AXES] = np.asarray(r.axes, dtype=np.float64)
    img.field_data[N.RASTER_SIDECAR] = [json.dumps(r.sidecar())]
    return img


def _raster_blocks(rasters):
    import pyvista as pv

    blocks = pv.MultiBlock()
    for r in rasters:
        blocks.append(_raster_image(r), r.side)
    return blocks
