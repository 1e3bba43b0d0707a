"""The 3-D view: draws the document's surface and layers, overlays, the raking light, picking.

It observes the models (document, measurements, sections) and never changes them except through
the pick callback, which the controller routes to the right model.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pyvista as pv

from stelaevis._core import names
from stelaevis.gui import services
from stelaevis.gui.models import Document, Measurements, Sections

SURFACE = "surface"
#: the colour bar's place (left edge) and width, fractions of the view's width; moved left
#: where its title or labels would pass the right edge (:meth:`Viewer._place_colour_bar`)
COLOUR_BAR_X = 0.88
COLOUR_BAR_WIDTH = 0.05
#: pixels kept free between the colour bar's widest text and the view's right edge
COLOUR_BAR_MARGIN_PX = 6.0


def _text_box(prop, text: str, dpi: int) -> tuple[float, float]:
    """Width and height in pixels of ``text`` drawn with the text property ``prop``."""
    import vtk

    box = [0, 0, 0, 0]
    if not text or not vtk.vtkTextRenderer.GetInstance().GetBoundingBox(prop, text, box, dpi):
        return 0.0, 0.0
    return float(box[1] - box[0] + 1), float(box[3] - box[2] + 1)



def nice_length(limit: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``limit`` (> 0): a scale bar's length."""
    if not limit > 0 or not math.isfinite(limit):
        return 0.0
    k = math.floor(math.log10(limit))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0 ** k <= limit * (1 + 1e-12):
            return float(f"{m * 10.0 ** k:.12g}")
    return float(f"{10.0 ** (k - 1) * 5:.12g}")


def length_label(mm: float) -> str:
    """A length in mm as a short label: ``"50 mm"``, ``"0.2 mm"``, ``"2 m"``, ``"20 µm"``."""
    if mm >= 1000.0:
        return f"{mm / 1000.0:g} m"
    if mm < 0.1:
        return f"{mm * 1000.0:g} µm"
    return f"{mm:g} mm"


class Viewer:
    """Wraps a ``pyvistaqt.QtInteractor`` and keeps it in sync with the models."""

    def __init__(self, plotter, document: Document, measurements: Measurements,
                 sections: Sections):
        self.plotter = plotter
        self.doc = document
        self.meas = measurements
        self.sections = sections
        self.azimuth = 135.0
        self.elevation = 30.0
        self.raking = True
        self.intensity = 1.0
        self.on_pick: Callable | None = None
        self.pick_mode: str = "navigate"
        self._picking_on = False
        self._overlay_names: set[str] = set()
        self._side_on: set[int] = set()      # positioned sherds already turned side-on
        self._normals: dict[int, np.ndarray] = {}   # display normals per surface mesh
        self.last_display = None        # the display values of the shown layer (for tests)
        document.subscribe(self._on_document)
        measurements.subscribe(self._on_measurements)
        sections.subscribe(self._on_sections)
        plotter.set_background("white", top="lightsteelblue")
        self.set_light(self.azimuth, self.elevation)
        self.colour_bar_title: str | None = None   # the legend of the shown layer (tests)
        self._colour_bar_fit: int | None = None   # the view width it was last placed for
        plotter.renderer.AddObserver("StartEvent", lambda *_: self._place_colour_bar())
        self._show_hint()
        try:
            plotter.add_axes(interactive=False, color="black")   # orientation axes
        except Exception:  # noqa: BLE001 - a build without the widget still shows the mesh
            pass
        self.scale_bar = None

    def _show_scale_bar(self) -> None:
        """A live scale bar: a round length (1, 2 or 5 x 10^k mm) that follows the zoom."""
        if self.scale_bar is not None:
            return
        import vtk

        pts = vtk.vtkPoints()
        pts.SetNumberOfPoints(6)
        lines = vtk.vtkCellArray()
        for a, b in ((0, 1), (2, 3), (4, 5)):       # the bar and its two end ticks
            lines.InsertNextCell(2)
            lines.InsertCellPoint(a)
            lines.InsertCellPoint(b)
        poly = vtk.vtkPolyData()
        poly.SetPoints(pts)
        poly.SetLines(lines)
        mapper = vtk.vtkPolyDataMapper2D()
        mapper.SetInputData(poly)
        bar = vtk.vtkActor2D()
        bar.SetMapper(mapper)
        bar.GetProperty().SetColor(0, 0, 0)
        bar.GetProperty().SetLineWidth(2)
        text = vtk.vtkTextActor()
        tp = text.GetTextProperty()
        tp.SetColor(0, 0, 0)
        tp.SetFontSize(14)
        tp.SetJustificationToCentered()
        ren = self.plotter.renderer
        ren.AddViewProp(bar)
        ren.AddViewProp(text)
        self.scale_bar = (bar, text, poly)
        self.scale_bar_label = ""
        self.scale_bar_length = 0.0
        ren.AddObserver("StartEvent", lambda *_: self._update_scale_bar())
        self._update_scale_bar()

    def _update_scale_bar(self) -> None:
        """Place the bar for the current zoom (called before every render)."""
        if self.scale_bar is None:
            return
        bar, text, poly = self.scale_bar
        ren = self.plotter.renderer
        w, h = ren.GetSize()
        cam = ren.GetActiveCamera()
        if cam.GetParallelProjection():
            world_h = 2.0 * cam.GetParallelScale()
        else:
            world_h = 2.0 * cam.GetDistance() * math.tan(math.radians(cam.GetViewAngle()) / 2)
        visible = self.doc.is_open and w > 0 and h > 0 and world_h > 0
        bar.SetVisibility(visible)
        text.SetVisibility(visible)
        if not visible:
            return
        mm_per_px = world_h / h
        length = nice_length(0.25 * w * mm_per_px)
        px = length / mm_per_px
        x0, y0, tick = (w - px) / 2.0, 24.0, 6.0
        P = poly.GetPoints()
        for i, (x, y) in enumerate(((x0, y0), (x0 + px, y0), (x0, y0 - tick), (x0, y0 + tick),
                                    (x0 + px, y0 - tick), (x0 + px, y0 + tick))):
            P.SetPoint(i, x, y, 0.0)
        P.Modified()
        poly.Modified()
        self.scale_bar_length = length
        self.scale_bar_label = length_label(length)
        text.SetInput(self.scale_bar_label)
        text.SetPosition(w / 2.0, y0 + tick + 2)

    def _colour_bar(self, lay, values, mask, clip=None) -> None:
        """The shown layer's colour bar: its quantity and unit, over the grey range shown."""
        p = self.plotter
        if self.colour_bar_title is not None:
            try:
                p.remove_scalar_bar(self.colour_bar_title, render=False)
            except (KeyError, ValueError, AttributeError):
                pass
            self.colour_bar_title = None
        if lay is None:
            return
        lims = services.grey_limits(values, clip=clip or lay.style.clip, mask=mask)
        if lims is None or not lims[1] > lims[0]:
            return
        what, unit = services.quantity(lay.array)
        title = f"{what}\n[{unit}]" if unit else what
        cmap = lay.style.cmap + ("_r" if lay.style.invert else "")
        lut = pv.LookupTable(cmap=cmap, scalar_range=lims)
        mapper = pv.DataSetMapper()
        mapper.lookup_table = lut
        mapper.scalar_range = lims
        p.add_scalar_bar(title=title, mapper=mapper, n_labels=3, fmt="%.3g", color="black",
                         vertical=True, position_x=COLOUR_BAR_X, position_y=0.3, height=0.45,
                         width=COLOUR_BAR_WIDTH, title_font_size=11, label_font_size=10,
                         render=False, unconstrained_font_size=True)
        self.colour_bar_title = title
        self._colour_bar_fit = None
        self._place_colour_bar()

    def _place_colour_bar(self) -> None:
        """Keep the colour bar's title and labels inside the view (called before every render).

        The title is centred over the bar and the labels are right of it, in fixed font sizes:
        in a narrow view (the docks open beside it) a bar at a fixed fraction of the width put
        the end of a title such as "obscurance (VO)" past the view's right edge. The bar is
        moved left, in pixels, until its widest text ends :data:`COLOUR_BAR_MARGIN_PX` inside.
        """
        title = self.colour_bar_title
        if title is None:
            return
        bars = self.plotter.scalar_bars
        if title not in bars.keys():
            return
        bar = bars[title]
        ren = self.plotter.renderer
        w, _ = ren.GetSize()
        if w <= 0 or self._colour_bar_fit == w:
            return
        win = ren.GetRenderWindow()
        dpi = win.GetDPI() if win is not None else 72
        bar_w = COLOUR_BAR_WIDTH * w
        title_w = _text_box(bar.GetTitleTextProperty(), bar.GetTitle(), dpi)[0]
        lut = bar.GetLookupTable()
        lo, hi = lut.GetRange() if lut is not None else (0.0, 1.0)
        fmt = bar.GetLabelFormat()
        labels = [fmt % v for v in (lo, 0.5 * (lo + hi), hi)]
        label_w = max(_text_box(bar.GetLabelTextProperty(), t, dpi)[0] for t in labels)
        # the top label is centred on the bar's end: half its height above it, under the title
        label_h = _text_box(bar.GetLabelTextProperty(), labels[-1], dpi)[1]
        bar.SetVerticalTitleSeparation(int(math.ceil(label_h / 2.0)) + 2)
        # the title's half-width right of the bar's centre, the labels right of the bar
        right = max(title_w / 2.0, bar_w / 2.0 + label_w + 4.0)
        x = min(COLOUR_BAR_X * w, w - COLOUR_BAR_MARGIN_PX - right - bar_w / 2.0)
        x = max(x, 0.0)
        bar.GetPositionCoordinate().SetValue(x / w, bar.GetPositionCoordinate().GetValue()[1])
        self._colour_bar_fit = w

    def _show_hint(self) -> None:
        self.plotter.add_text("Open a mesh: File > Open, drop a file here,\n"
                              "or File > Open sample", position="upper_left", font_size=11,
                              color="#333333", name="hint")

    # --- drawing ---------------------------------------------------------------------------
    def _on_document(self, event, payload) -> None:
        if event == "closed":
            self.plotter.clear_actors()
            self._overlay_names.clear()
            self._show_hint()
            self.render()
            return
        reset = event == "opened"
        self.redraw(reset_camera=reset)

    def redraw(self, reset_camera: bool = False) -> None:
        doc = self.doc
        p = self.plotter
        if not doc.is_open:
            return
        p.remove_actor("hint", render=False)
        surface = doc.surface_mesh()
        disp = pv.PolyData()
        disp.shallow_copy(surface)
        # vertex normals computed once per surface (the library's area-weighted normals) and
        # given to the mapper: a style change then redraws without recomputing them
        key = id(surface)
        if key not in self._normals:
            self._normals = {k: v for k, v in self._normals.items()
                             if any(id(m) == k for m in self._surfaces())}
            self._normals[key] = services.display_normals(surface)
        disp.point_data["_normals"] = self._normals[key]
        disp.point_data.active_normals_name = "_normals"
        kwargs = dict(name=SURFACE, smooth_shading=False, interpolation="gouraud",
                      show_scalar_bar=False, reset_camera=False, pickable=True, render=False)
        self.last_display = None
        self._show_scale_bar()
        lay = doc.layer(doc.active) if doc.active is not None else None
        if lay is not None and np.asarray(lay.data.point_data[lay.array]).ndim == 2:
            # the scan's own vertex colours
            self._colour_bar(None, None, None)
            disp.point_data["_rgb"] = np.asarray(lay.data.point_data[lay.array])[:, :3]
            p.add_mesh(disp, scalars="_rgb", rgb=True, opacity=lay.style.opacity,
                       ambient=0.5, diffuse=0.6, specular=0.0, **kwargs)
        elif lay is not None:
            values = np.asarray(lay.data.point_data[lay.array])
            mask = None
            clip = lay.style.clip
            if values.dtype.kind in "biu":
                clip = (0.0, 1.0)     # a mask or region ids: their whole range, every vertex
            elif lay.info.get("mask_array") in lay.data.point_data:
                mask = np.asarray(lay.data.point_data[lay.info["mask_array"]]) == 0
            grey = services.grey_map(values, clip=clip, invert=lay.style.invert, mask=mask)
            disp.point_data["_display"] = grey.astype(np.float32)
            self.last_display = grey
            # mostly ambient: the grey levels stay readable, the light still rakes a little
            p.add_mesh(disp, scalars="_display", cmap=lay.style.cmap, clim=(0, 255),
                       opacity=lay.style.opacity, ambient=0.6, diffuse=0.45, specular=0.0,
                       **kwargs)
            self._colour_bar(lay, values, mask, clip)
        else:
            self._colour_bar(None, None, None)
            p.add_mesh(disp, color="#d8cfc0", ambient=0.12, diffuse=0.9, specular=0.05,
                       **kwargs)
        # push the surface's polygons back so lines lying on it (edges, paths) stay visible
        mapper = p.actors[SURFACE].GetMapper()
        mapper.SetResolveCoincidentTopologyToPolygonOffset()
        mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(2.0, 2.0)
        for name in list(self._overlay_names):
            if name.startswith("lines:"):
                p.remove_actor(name, render=False)
                self._overlay_names.discard(name)
        for lay in doc.lines_on():
            if lay.data is not None and lay.data.n_points:
                name = f"lines:{lay.id}"
                p.add_mesh(lay.data, color=lay.style.color,
                           line_width=max(lay.style.line_width, 2.5),
                           name=name, pickable=False, reset_camera=False, render=False,
                           render_lines_as_tubes=False, show_scalar_bar=False)
                self._overlay_names.add(name)
        self._remove("axis")
        c = names.read_array(surface, names.AXIS_POINT)
        d = names.read_array(surface, names.AXIS_DIRECTION)
        if c is not None and d is not None:
            # a sherd in drawing position: show its rotation axis across the object
            c, d = c.ravel()[:3], d.ravel()[:3]
            half = 0.75 * surface.length
            self._add_overlay("axis", pv.Line(c - half * d, c + half * d), color="blue",
                              line_width=2)
        if reset_camera:
            p.view_xy()
            p.reset_camera()
        if c is not None and d is not None and id(surface) not in self._side_on:
            self._side_on.add(id(surface))
            self.view_side_on(d)
        self.render()

    def view_side_on(self, direction) -> None:
        """Look at a positioned sherd side-on: its axis vertical, the sherd right of it.

        The drawing position puts the axis along +z and the sherd at +x; the camera looks along
        +y (the sherd on the right of the axis, as in the profile drawing), ``direction`` up.
        """
        p = self.plotter
        d = np.asarray(direction, float).ravel()[:3]
        d = d / np.linalg.norm(d)
        side = np.cross(np.array([1.0, 0, 0]), d)       # -y for the axis +z
        if np.linalg.norm(side) < 1e-6:
            side = np.cross(np.array([0.0, 1, 0]), d)
        side /= np.linalg.norm(side)
        cam = p.camera
        focal = np.asarray(self.doc.surface_mesh().center, float)
        dist = max(float(self.doc.surface_mesh().length), 1e-6) * 2.0
        cam.focal_point = tuple(focal)
        cam.position = tuple(focal + dist * side)
        cam.up = tuple(d)
        p.reset_camera(render=False)

    def _surfaces(self) -> list:
        doc = self.doc
        return [doc.mesh] + [x.data for x in doc.layers if x.kind == "surface"]

    def render(self) -> None:
        self.plotter.render()

    def _remove(self, prefix: str) -> None:
        for name in [n for n in self._overlay_names if n.startswith(prefix)]:
            self.plotter.remove_actor(name, render=False)
            self._overlay_names.discard(name)

    def _add_overlay(self, name: str, mesh, **kwargs) -> None:
        kwargs.setdefault("pickable", False)
        kwargs.setdefault("reset_camera", False)
        kwargs.setdefault("render", False)
        self.plotter.add_mesh(mesh, name=name, **kwargs)
        self._overlay_names.add(name)

    def _marker_radius(self) -> float:
        if not self.doc.is_open:
            return 1.0
        return max(self.doc.mesh.length * 0.004, 1e-3)

    def _on_measurements(self, event, payload) -> None:
        self._remove("pick:")
        for i, pt in enumerate(self.meas.picks):
            self._add_overlay(f"pick:{i}", pv.Sphere(radius=self._marker_radius(), center=pt),
                              color="gold")
        self._remove("path:")
        for i, g in enumerate(self.meas.graphics):
            path = g.get("path")
            if path is not None and len(path) >= 2:
                self._add_overlay(f"path:{i}", pv.lines_from_points(np.asarray(path)),
                                  color="magenta", line_width=3)
            seg = g.get("segment")
            if seg is not None:
                self._add_overlay(f"path:{i}s", pv.Line(seg[0], seg[1]), color="orange",
                                  line_width=2)
        self._remove("region")
        if self.meas.region is not None and self.doc.is_open:
            mask = np.asarray(self.meas.region, dtype=bool)
            surf = self.doc.surface_mesh()
            if mask.shape[0] == surf.n_points and mask.any():
                sel = surf.extract_points(mask, adjacent_cells=False)
                if sel.n_points:
                    self._add_overlay("region", sel, color="deepskyblue", opacity=0.55)
        self.render()

    def _on_sections(self, event, payload) -> None:
        self._remove("section")
        sec = self.sections.current
        if sec is not None and sec.profile is not None:
            lines = services.profile_lines(sec.profile)
            if lines.n_points:
                self._add_overlay("section", lines, color="red", line_width=3)
            elif sec.p0 is not None and sec.p1 is not None:
                self._add_overlay("section", pv.Line(sec.p0, sec.p1), color="red",
                                  line_width=3)
        self.render()

    # --- light -----------------------------------------------------------------------------
    def set_light(self, azimuth: float, elevation: float, *, raking: bool | None = None,
                  intensity: float | None = None) -> None:
        """Light the scene from ``azimuth`` and ``elevation`` (degrees).

        Directional light from ``azimuth`` (deg, around the view axis, 0 = from the right,
        90 = from the top of the screen) and ``elevation`` (deg above the viewed surface; 90 =
        head-on, 5-20 = raking). ``raking=False`` uses a plain headlight.
        """
        self.azimuth, self.elevation = float(azimuth), float(elevation)
        if raking is not None:
            self.raking = bool(raking)
        if intensity is not None:
            self.intensity = float(intensity)
        p = self.plotter
        p.remove_all_lights()
        if self.raking:
            az, el = math.radians(self.azimuth), math.radians(self.elevation)
            pos = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
            light = pv.Light(position=pos, focal_point=(0, 0, 0), light_type="camera light",
                             intensity=self.intensity)
            light.positional = False
            p.add_light(light)
            # a weak fill so the shadowed side is not black
            fill = pv.Light(position=(0, 0, 1), light_type="camera light",
                            intensity=0.15 * self.intensity)
            p.add_light(fill)
        else:
            p.add_light(pv.Light(light_type="headlight", intensity=self.intensity))
        self.render()

    def light_direction(self) -> np.ndarray:
        """Unit vector from the scene toward the raking light, in world coordinates."""
        cam = self.plotter.camera
        view = np.asarray(cam.position) - np.asarray(cam.focal_point)
        view /= np.linalg.norm(view)
        up = np.asarray(cam.up, dtype=float)
        up -= view * up.dot(view)
        up /= np.linalg.norm(up)
        right = np.cross(up, view)
        az, el = math.radians(self.azimuth), math.radians(self.elevation)
        d = math.cos(el) * (math.cos(az) * right + math.sin(az) * up) + math.sin(el) * view
        return d / np.linalg.norm(d)

    # --- camera ----------------------------------------------------------------------------
    def view_direction(self) -> tuple[float, float, float]:
        """Unit direction the camera looks along (from the eye to the focal point)."""
        cam = self.plotter.camera
        d = np.asarray(cam.focal_point) - np.asarray(cam.position)
        d /= np.linalg.norm(d)
        return tuple(float(x) for x in d)

    def view_up(self) -> tuple[float, float, float]:
        return tuple(float(x) for x in self.plotter.camera.up)

    # --- camera ----------------------------------------------------------------------------
    def camera_state(self) -> dict:
        """The camera as plain values (saved in projects)."""
        cam = self.plotter.camera
        return {"position": list(map(float, cam.position)),
                "focal_point": list(map(float, cam.focal_point)),
                "view_up": list(map(float, cam.up)),
                "view_angle": float(cam.view_angle),
                "parallel_projection": bool(cam.parallel_projection),
                "parallel_scale": float(cam.parallel_scale)}

    def set_camera_state(self, state: dict | None) -> None:
        """Put the camera back where :meth:`camera_state` found it."""
        if not state:
            return
        cam = self.plotter.camera
        cam.position = state["position"]
        cam.focal_point = state["focal_point"]
        cam.up = state["view_up"]
        cam.view_angle = state.get("view_angle", cam.view_angle)
        cam.parallel_projection = bool(state.get("parallel_projection", False))
        cam.parallel_scale = state.get("parallel_scale", cam.parallel_scale)
        self.plotter.renderer.ResetCameraClippingRange()
        self.render()

    # --- picking ---------------------------------------------------------------------------
    def set_pick_mode(self, mode: str) -> None:
        """``"navigate"`` (no picking), ``"distance"``, ``"brush"`` or ``"section"``."""
        self.pick_mode = mode
        p = self.plotter
        if mode == "navigate":
            if self._picking_on:
                p.disable_picking()
                self._picking_on = False
            return
        if not self._picking_on:
            p.enable_surface_point_picking(
                callback=self._picked, show_message=False, show_point=False,
                left_clicking=True, tolerance=0.01)
            self._picking_on = True

    def _picked(self, point, *args) -> None:
        if point is None or self.on_pick is None:
            return
        self.on_pick(self.pick_mode, tuple(float(x) for x in np.asarray(point).ravel()[:3]))

    def screenshot(self, path: str, scale: int = 1) -> None:
        self.plotter.screenshot(path, scale=scale)
