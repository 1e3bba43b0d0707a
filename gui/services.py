"""The one place where the GUI calls the library (no Qt here, no maths either).

Every call the app makes into ``stelaevis`` and ``stelaevis.filters`` goes through this module, so
a library signature that changes is fixed here only. :func:`feature` tells whether a capability
of :mod:`stelaevis.registry` can be loaded; actions whose piece is missing are disabled with the
reason as their tooltip.
"""

from __future__ import annotations

import importlib
import json
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from stelaevis import registry
from stelaevis.gui import operations

ProgressFn = Callable[[float, str], bool]


def _lookup(module: str, attr: str):
    return getattr(importlib.import_module(module), attr)


def _fn(name: str):
    """The function of the capability ``name`` (see :mod:`stelaevis.registry`)."""
    return registry.resolve(registry.get(name))


def feature(name: str) -> tuple[bool, str]:
    """``(available, reason)`` for the capability ``name`` of :mod:`stelaevis.registry`."""
    cap = registry.find(name)
    if cap is None:
        return False, f"unavailable: this build declares no {name}"
    try:
        registry.resolve(cap)
    except ImportError as exc:
        return False, f"unavailable: {cap.module} is not installed in this build ({exc})"
    except AttributeError:
        return False, f"unavailable: {cap.function} does not exist in this build"
    return True, ""


def operation_available(op: operations.Operation) -> tuple[bool, str]:
    """Whether the filter class or function of ``op`` can be imported, and why not.

    Whether the filter class (or, without one, the function) of ``op`` can be imported
    (and the reason if not).
    """
    target = op.filter or op.function
    try:
        operations.resolve(target)
    except (ImportError, AttributeError, TypeError) as exc:
        return False, f"unavailable in this build: {target} ({exc})"
    return True, ""


# --- files -------------------------------------------------------------------------------------
def units_were_guessed(mesh) -> tuple[str, bool]:
    """``(file_unit, guessed)`` from the reader's source record."""
    src = source_info(mesh)
    return str(src.get("file_unit", "mm")), bool(src.get("units_guessed", False))


def read(path: str, units: str = "auto"):
    return _fn("read")(path, units=units)


def source_info(mesh) -> dict:
    from stelaevis._core import names

    return names.read_json(mesh, names.SOURCE) or {}


def validate(mesh):
    """The library's validation report, or None where this build has no validator."""
    if not feature("validate")[0]:
        return None
    return _fn("validate")(mesh)


def report_text(report) -> str:
    if report is None:
        ok, why = feature("validate")
        return "No validation report." if ok else f"Validation report {why}."
    return str(report)


def report_dict(report) -> dict:
    if report is None:
        return {}
    to_dict = getattr(report, "to_dict", None)
    return to_dict() if callable(to_dict) else {"report": str(report)}


def clean_advice(report, cleaned: bool) -> str:
    """The line under the mesh report about Clean ("" when there is nothing to say).

    Clean is recommended only while it has something to repair and has not run on this mesh;
    once it has run, a defect it left is named as one Clean cannot repair (no endless advice).
    """
    if report is None or getattr(report, "is_clean", False):
        return ""
    if not cleaned:
        return ("Cleaning is recommended: press “Clean mesh”."
                if report_needs_cleaning(report) else "")
    left = [f"{n} {what}" for n, what in (
        (getattr(report, "n_non_manifold_edges", 0), "non-manifold edges"),
        (getattr(report, "n_non_manifold_vertices", 0), "non-manifold vertices"),
        (getattr(report, "n_degenerate_faces", 0), "degenerate faces"),
        (getattr(report, "n_duplicate_vertices", 0), "duplicate vertices"),
        (getattr(report, "n_inconsistent_edges", 0), "edges of inconsistent orientation"),
        (getattr(report, "n_non_triangles", 0), "non-triangle faces")) if n]
    return ("Clean has repaired all it can" + (f"; left: {', '.join(left)} (these need a "
                                                 "repair in a mesh editor)" if left else "")
            + ".")


def report_needs_cleaning(report) -> bool:
    """Whether the report lists problems that :func:`clean` fixes."""
    if report is None:
        return False
    if hasattr(report, "is_clean"):
        return not bool(report.is_clean)
    for attr in ("needs_cleaning", "needs_clean"):
        val = getattr(report, attr, None)
        if val is not None:
            return bool(val() if callable(val) else val)
    d = report_dict(report)
    for key in ("needs_cleaning", "problems", "issues", "warnings"):
        if key in d:
            return bool(d[key])
    return False


def clean(mesh):
    return _fn("clean")(mesh)


def rescale(mesh, factor=None, *, a=None, b=None, length=None):
    """The mesh scaled by ``factor``, or so that ``|b - a|`` becomes ``length`` mm."""
    return _fn("rescale")(mesh, factor, a=a, b=b, length=length)


def write(mesh, path: str, overwrite: bool = True) -> None:
    _fn("write")(mesh, path, overwrite=overwrite)


def sample(name: str):
    return _fn("load_sample")(name)


# --- processing --------------------------------------------------------------------------------
def filter_arguments(op: operations.Operation, values: dict | None = None) -> dict:
    """The operation's keyword arguments, keeping only those its filter knows."""
    return op.arguments(values)


def build_filter(op: operations.Operation, values: dict | None = None):
    """A ``stelaevis.filters`` instance of ``op`` with its parameters set (VTK setters)."""
    if op.filter is None:
        raise ValueError(f"{op.label}: its capability declares no VTK filter")
    cls = operations.resolve(op.filter)
    alg = cls()
    by_kw = {kw: vtk for vtk, (kw, _) in getattr(cls, "_parameters", {}).items()}
    for kw, value in filter_arguments(op, values).items():
        vtk_name = by_kw.get(kw)
        if vtk_name is None:
            raise ValueError(f"{op.label}: the filter {cls.__name__} has no parameter {kw!r}")
        getattr(alg, f"Set{vtk_name}")(value)
    return alg


def run_filter(alg, mesh, progress: ProgressFn | None = None):
    """Run a stelaevis filter on ``mesh`` (the same pipeline as a script), with cancel.

    ``progress(fraction, message)`` receives the filter's ProgressEvents; when it returns
    False the filter's AbortExecute is set, which the library turns into ``Cancelled`` at its
    next chunk.
    """
    import pyvista as pv

    from stelaevis.filters import run

    src = pv.PolyData()
    src.shallow_copy(mesh)   # own data object: the viewer keeps rendering the original
    alg.SetInputDataObject(0, src)
    if progress is not None:
        def on_progress(caller, _event):
            if progress(float(caller.GetProgress()), type(caller).__name__) is False:
                caller.SetAbortExecute(1)

        alg.AddObserver("ProgressEvent", on_progress)
    out = run(alg)
    result = out.copy(deep=False)
    result = pv.wrap(result)
    alg.SetInputDataObject(0, None)
    return result


def run_operation(op: operations.Operation, values: dict | None, mesh,
                  progress: ProgressFn | None = None):
    """Build the filter of ``op`` and run it on ``mesh``.

    The GUI's processing entry point (an operation whose capability has no VTK filter calls its
    function).
    """
    if op.filter is None:
        fn = operations.resolve(op.function)
        return fn(mesh, **filter_arguments(op, values), progress=progress)
    return run_filter(build_filter(op, values), mesh, progress)


def display_normals(mesh) -> np.ndarray:
    """Area-weighted unit vertex normals (float32) for smooth shading."""
    from stelaevis._core import meshutil
    V, F = meshutil.triangles(mesh)
    return meshutil.vertex_normals(V, F).astype(np.float32)


def grey_map(values, *, clip=(0.1, 0.9), invert: bool = False, mask=None):
    """Display values in [0, 255] with decile clipping (the library's mapping)."""
    fn = _fn("grey_map")
    lo, hi = clip
    return np.asarray(fn(values, lower=float(lo), upper=float(hi), invert=bool(invert),
                         mask=mask))


def grey_limits(values, *, clip=(0.1, 0.9), mask=None):
    """The values drawn black and white by :func:`grey_map` (a colour bar's range), or None."""
    from stelaevis.documents.colour import grey_limits as _limits

    lo, hi = clip
    return _limits(values, lower=float(lo), upper=float(hi), mask=mask)


def quantity(array: str) -> tuple[str, str]:
    """``(quantity in plain words, unit)`` of a point array, for legends."""
    from stelaevis._core import names

    return names.quantity(array)


def _field(mesh, key, kind):
    from stelaevis._core import names

    if kind == "text":
        return names.read_text(mesh, key)
    value = names.read_number(mesh, key)
    return int(value) if kind == "int" and value is not None else value


def result_summary(op_id: str, mesh) -> dict:
    """The figures an operation leaves on its result (field data), for the layer details."""
    from stelaevis._core import names
    out: dict[str, Any] = {}
    if op_id == "sherd_axis":
        res = _lookup("stelaevis.relief.axis", "axis_result")(mesh)
        d = res.to_dict()
        for k in ("point", "direction", "angle_error_estimate", "offset_error_estimate",
                  "residual_rms", "refined"):
            if k in d:
                out[k] = d[k]
        return out
    if op_id == "extract_relief":
        info = _lookup("stelaevis.relief.extraction", "relief_info")(mesh)
        out.update({k: v for k, v in info.items() if isinstance(v, (int, float, str, bool))})
        out["regions"] = len(_fn("relief_table")(mesh))
        return out
    keys = {"curvature_coloring": ((names.CURVATURE_LAMBDA, "number"),),
            "relief_edges": ((names.LINES_THRESHOLD, "number"), (names.LINES_KIND, "text")),
            "enhance": ((names.ENHANCE_ITERATIONS, "int"), (names.ENHANCE_STOP, "text")),
            }.get(op_id, ())
    for k, kind in keys:
        v = _field(mesh, k, kind)
        if v is not None:
            out[k] = v
    if op_id == "relief_edges":
        out["polylines"] = int(mesh.n_lines)
    if names.OPEN_BORDER in mesh.point_data:
        out["vertices near open edges (left out of the grey limits)"] = int(
            np.count_nonzero(mesh.point_data[names.OPEN_BORDER]))
    return out


def write_sherd_profile(mesh, path: str) -> str:
    """The sherd's profile (radius against height) as SVG at true scale or CSV."""
    return _lookup("stelaevis.relief.axis", "write_profile")(mesh, path, overwrite=True)


def write_relief_table(mesh, path: str) -> str:
    """The relief regions (area, heights, volume, box) to CSV or JSON."""
    return _lookup("stelaevis.relief.extraction", "write_relief_table")(mesh, path,
                                                                        overwrite=True)


# --- measurements ------------------------------------------------------------------------------
def _measure(name: str):
    if registry.find(name) is not None:
        return _fn(name)
    return _lookup("stelaevis.measure.measurements", name)


def euclidean_distance(mesh, p, q, context=None):
    return _measure("euclidean_distance")(mesh, p, q, context=context)


def geodesic_distance(mesh, p, q, context=None):
    # the exact edge-flip geodesic: the value is the length of the path that is drawn
    return _measure("geodesic_distance")(mesh, p, q, method="exact", path=True,
                                         context=context)


def select_sphere(mesh, center, radius):
    from stelaevis.measure.measurements import select_sphere as _select

    return _select(mesh, center, radius)


def region_area(mesh, mask, context=None):
    return _measure("region_area")(mesh, mask, context=context)


def carving_volume(mesh, mask, context=None):
    return _measure("carving_volume")(mesh, mask, context=context)


def carving_depth(mesh, mask, context=None):
    return _measure("carving_depth")(mesh, mask, context=context)


def volume(mesh, context=None):
    return _measure("volume")(mesh, context=context)


def save_measurements(records, path: str) -> None:
    _measure("save_measurements")(list(records), path, overwrite=True)   # the dialog asked


def record_row(record) -> tuple[str, str, str, str]:
    """The measurements table's row of a record: quantity, value, unit, method.

    A carving depth says its sense: a sunken carving's depth, or a raised one's height above
    the reference (the library's signed depth is then negative), and the method says which.
    """
    d = record_dict(record)
    value = d.get("value")
    kind = str(d.get("kind", d.get("name", ""))).replace("_", " ")
    method = str(d.get("method", ""))
    extra = d.get("extra") or {}
    if d.get("kind") == "carving_depth" and isinstance(value, (int, float)):
        raised = extra.get("sense", "raised" if value < 0 else "sunken") == "raised"
        if raised:
            kind = "raised height"
            value = float(extra.get("height", -value))
            method = ("raised carving (relief): height above the reference, 99th percentile "
                      f"(signed depth {d['value']:.4g} mm); " + method)
        else:
            kind = "carving depth (sunken)"
            method = "sunken carving: depth below the reference; " + method
    text = f"{value:.4g}" if isinstance(value, (int, float)) else str(value)
    return kind, text, str(d.get("unit", "")), method


def record_dict(record) -> dict:
    """A measurement record as a plain dict (for the table and the project file)."""
    for attr in ("to_dict", "as_dict"):
        fn = getattr(record, attr, None)
        if callable(fn):
            return dict(fn())
    if isinstance(record, dict):
        return dict(record)
    from dataclasses import asdict, is_dataclass

    if is_dataclass(record):
        return asdict(record)
    return {"value": getattr(record, "value", None), "unit": getattr(record, "unit", ""),
            "method": getattr(record, "method", ""), "inputs": getattr(record, "inputs", {})}


def record_from_dict(d: dict):
    """Rebuild a library record from :func:`record_dict` output (for reopened projects)."""
    cls = _measure("Measurement")
    fields = ("kind", "value", "unit", "method", "inputs", "extra")
    return cls(**{k: d[k] for k in fields if k in d})


def record_path(record):
    """The polyline of a geodesic record (K, 3) in mm, or None."""
    extra = getattr(record, "extra", None)
    if extra is None and isinstance(record, dict):
        extra = record.get("extra")
    val = (extra or {}).get("path")
    return None if val is None else np.asarray(val, dtype=float)


# --- sections ----------------------------------------------------------------------------------
def section_from_line(mesh, p0, p1, view_direction):
    return _fn("section_from_line")(mesh, p0, p1, view_direction=view_direction)


def cross_section(mesh, origin, normal):
    return _fn("cross_section")(mesh, origin=origin, normal=normal)


def plot_profile(profile, ax):
    """Draw the profile at true scale into ``ax`` (one axes, or two: profile and relief)."""
    return _fn("plot_profile")(profile, ax=ax)


def profile_lines(profile):
    """The section polylines as a PyVista PolyData (to draw on the 3-D view)."""
    return profile.to_polydata()


def save_profile(profile, path: str) -> None:
    """Export a profile: CSV/SVG/DXF by extension (the library's writer)."""
    for attr in ("save", "to_file", "export"):
        fn = getattr(profile, attr, None)
        if callable(fn):
            fn(path, overwrite=True)     # the save dialog asked before replacing a file
            return
    fn = getattr(importlib.import_module("stelaevis.measure.section"), "save_profile", None)
    if fn is None:
        raise RuntimeError("this build of stelaevis.measure.section cannot export profiles")
    fn(profile, path, overwrite=True)


# --- projection, drawings ----------------------------------------------------------------------
def project(mesh, *, sides, pixel: float, layer: str | None, directions=None, up=None,
            progress: ProgressFn | None = None):
    """Orthographic rasters (list of ``stelaevis.measure.projection.Raster``).

    ``sides`` may name ``"best"`` (the side with the most relief); ``directions`` adds views
    along those directions with ``up`` as the image up.
    """
    fn = _fn("project")
    return fn(mesh, sides=list(sides), pixel=float(pixel), layer=layer,
              directions=directions, up=up, progress=progress)


def save_raster(raster, folder: str, stem: str, layer: str | None = None) -> list[str]:
    """Write a raster's DEM/mask/layer TIFFs, PNG with scale bar and JSON sidecar."""
    return [os.fspath(p) for p in raster.save(folder, stem, layer=layer, overwrite=True)]


def lines_to_svg(lines, path: str, *, view_direction=None, view_up=None, mesh=None) -> str:
    """The 2-D line drawing of ``lines`` seen along ``view_direction`` (true scale SVG)."""
    fn = _fn("lines_to_svg")
    kwargs: dict[str, Any] = {"overwrite": True}     # the save dialog asked before replacing
    if view_direction is not None:
        kwargs["view"] = np.asarray(view_direction, dtype=float)
    if view_up is not None:
        kwargs["up"] = np.asarray(view_up, dtype=float)
    if mesh is not None:
        kwargs["mesh"] = mesh
    return fn(lines, path, **kwargs)


def to_json(obj) -> str:
    from stelaevis._core.provenance import _json_default

    return json.dumps(obj, default=_json_default, indent=2)
