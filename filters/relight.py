"""``RelightFilter``: raking-light renders in a VTK pipeline.

No maths here: the filter wraps its input with PyVista, calls
:func:`stelaevis.relight.render` with the declared parameters and converts the
:class:`~stelaevis.relight.Stack` it returns into a ``vtkImageData``. The exaggerated-shading
and radiance-scaling layers are generated filters (``ExaggeratedShadingFilter``,
``RadianceScalingFilter``: vtkPolyData in, the same with one point array more). Example::

    from stelaevis.filters import RelightFilter, run
    f = RelightFilter()
    f.SetInputConnection(reader.GetOutputPort())
    f.SetPixel(0.2); f.SetAzimuths(16); f.SetElevations((10, 25))
    image = run(f, port=1)[0]              # ImageData; image["relight"] has 32 components
    f.stack.images[0]                      # the same renders as a Stack
"""

from __future__ import annotations

import json

import numpy as np

from stelaevis._core import names as N
from stelaevis.filters._generated import CapabilityFilter
from stelaevis.relight.render import render


class RelightFilter(CapabilityFilter, capability="relight"):
    """vtkPolyData → port 0: the input unchanged; port 1: the renders as one ``vtkImageData``.

    Port 1 is a ``vtkMultiBlockDataSet`` holding that image as its one block, named by the side
    (as ``ProjectionFilter``'s rasters: an image's extent is known only once it is rendered,
    and VTK's executive crops a bare image output to the extent announced before). The image is
    in the view's frame (mm), laid out as ``ProjectionFilter``'s rasters:
    dimensions (W, H, 1), spacing = the pixel size, origin (u0 + pixel/2, v0 − (H − ½)·pixel,
    0); its point (i, j) is raster pixel (row H − 1 − j, column i). Point arrays: ``relight``
    (float32, one component per light in the stack's order for a grey albedo, three per light
    — R, G, B of light k at 3k … 3k + 2 — for a colour one; the active scalars), ``mask``
    (uint8) and ``dem`` (float32 mm toward the viewer, NaN off the object). Field data:
    ``lights`` (N × 2: azimuth, elevation in degrees, raster frame), ``light_vectors`` (N × 3,
    raster frame), ``world_lights`` (N × 3), ``side``, ``center``, ``axes`` (rows a_u, a_v, d)
    and ``sidecar`` (JSON: pixel size, parameters, provenance).

    ``filter.stack`` keeps the :class:`~stelaevis.relight.Stack` of the same computation
    (``stelaevis.relight.write_stack(filter.stack, path)``, ``fit_ptm(filter.stack)``).

    Setters (from the declaration of ``relight``): ``SetPixel`` (mm/pixel, 0.2), ``SetSide``,
    ``SetAzimuths`` (16), ``SetElevations`` ((10, 25)), ``SetAzimuth``/``SetElevation`` (one
    light), ``SetLights``, ``SetShadows`` (``ShadowsOn``/``Off``), ``SetAmbient``,
    ``SetAlbedo``, ``SetNormals``, ``SetDirection``, ``SetUp``, ``SetFront``, ``SetMarginPx``,
    ``SetLayer``.
    """

    _output_types = ("vtkPolyData", "vtkMultiBlockDataSet")

    def __init__(self):
        super().__init__()
        self.stack = None

    def compute(self, mesh):
        """Render the input mesh; returns it (port 0) and the renders as an image (port 1)."""
        import pyvista as pv

        self.stack = None
        self.stack = render(mesh, progress=self._progress, **self.parameters())
        blocks = pv.MultiBlock()
        blocks.append(stack_image(self.stack), self.stack.surface.side)
        return mesh, blocks


def stack_image(stack):
    """A :class:`~stelaevis.relight.Stack` as a ``pyvista.ImageData`` (layout above)."""
    import pyvista as pv

    surf = stack.surface
    H, W = surf.shape
    p = float(surf.pixel)
    img = pv.ImageData(dimensions=(W, H, 1), spacing=(p, p, p),
                       origin=(surf.u0 + 0.5 * p, surf.v0 - (H - 0.5) * p, 0.0))
    images = np.asarray(stack.images, dtype=np.float32)          # (N, H, W) or (N, H, W, 3)
    # raster rows run downward, VTK's j upward; x varies fastest in both
    flipped = images[:, ::-1]
    per_pixel = np.moveaxis(flipped, 0, -1 if images.ndim == 3 else -2)  # (H, W, [3,] N)
    if images.ndim == 4:                                        # (H, W, 3, N) → (H, W, N, 3)
        per_pixel = np.swapaxes(per_pixel, -1, -2)
    img.point_data[N.RELIGHT_STACK] = np.ascontiguousarray(per_pixel.reshape(H * W, -1))
    img.point_data[N.RASTER_MASK] = np.ascontiguousarray(
        np.flipud(surf.mask).reshape(-1)).astype(np.uint8)
    img.point_data[N.RASTER_DEM] = np.ascontiguousarray(
        np.flipud(np.asarray(surf.dem, dtype=np.float32)).reshape(-1))
    img.point_data.active_scalars_name = N.RELIGHT_STACK
    img.field_data[N.RELIGHT_LIGHTS] = np.column_stack([stack.azimuth, stack.elevation])
    img.field_data[N.RELIGHT_LIGHT_VECTORS] = np.asarray(stack.lights, dtype=np.float64)
    img.field_data[N.RELIGHT_WORLD_LIGHTS] = np.asarray(stack.world_lights(), dtype=np.float64)
    img.field_data[N.RASTER_SIDE] = [surf.side]
    img.field_data[N.RASTER_CENTER] = np.asarray(surf.center, dtype=np.float64).reshape(1, 3)
    img.field_data[N.RASTER_AXES] = np.asarray(surf.axes, dtype=np.float64)
    img.field_data[N.RASTER_SIDECAR] = [json.dumps(
        {"pixel_mm": p, "parameters": surf.parameters, "provenance": surf.provenance},
        default=_jsonable)]
    return img


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)
