"""Project files (JSON) and crash recovery; no Qt.

A project stores the mesh path and units, whether it was cleaned, every layer with its operation
and parameters, the measurements, the sections and the light. The arrays of each layer are cached
beside it in ``<project>.layers/<id>.vtp`` so reopening is instant; a layer whose cache is
missing is recomputed from its parameters.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pyvista as pv

from stelaevis._core.fileutil import atomic_write, atomic_write_text
from stelaevis.gui import services
from stelaevis.gui.models import Document, Layer, Measurements, SectionLine, Sections

FORMAT = "stelaevis-project"
VERSION = 1
SUFFIX = ".stelaevis.json"


def cache_dir(project_path: str | os.PathLike) -> Path:
    p = Path(project_path)
    name = p.name[: -len(SUFFIX)] if p.name.endswith(SUFFIX) else p.stem
    return p.with_name(name + ".layers")


def _saved(doc: Document) -> list:
    """The layers a project keeps (the file's own colours come back with the file)."""
    return [lay for lay in doc.layers if lay.operation != "scan_colours"]


def to_dict(doc: Document, meas: Measurements, sections: Sections, light: dict,
            project_path: str | os.PathLike | None = None, camera: dict | None = None,
            viewpoints: dict | None = None) -> dict:
    mesh_path = doc.path
    rel = None
    if mesh_path and project_path:
        try:
            rel = os.path.relpath(mesh_path, os.path.dirname(os.path.abspath(project_path)))
        except ValueError:      # other drive on Windows
            rel = None
    return {
        "format": FORMAT,
        "version": VERSION,
        "mesh": {"path": os.path.abspath(mesh_path) if mesh_path else None,
                 "relative_path": rel, "units": doc.units, "cleaned": doc.cleaned},
        "layers": [lay.to_dict() for lay in _saved(doc)],
        "active": doc.active,
        "active_surface": doc.active_surface,
        "measurements": [services.record_dict(r) for r in meas.records],
        "measurement_graphics": [_graphics_dict(g) for g in meas.graphics],
        "sections": [s.to_dict() for s in sections.items],
        "light": dict(light),
        "camera": camera,
        "viewpoints": dict(viewpoints or {}),     # name -> camera, in the order saved
    }


def _graphics_dict(g: dict) -> dict:
    out = {}
    for k, v in g.items():
        try:
            out[k] = v.tolist() if hasattr(v, "tolist") else v
        except Exception:  # noqa: BLE001 - drawing hints are optional
            continue
    return out


def save(path: str | os.PathLike, doc: Document, meas: Measurements, sections: Sections,
         light: dict, *, cache_layers: bool = True, camera: dict | None = None,
         viewpoints: dict | None = None) -> Path:
    """Write the project JSON (atomically) and the layer cache; return the JSON path."""
    path = Path(path)
    data = to_dict(doc, meas, sections, light, path, camera, viewpoints)
    if cache_layers:
        cdir = cache_dir(path)
        files = {}
        for lay in _saved(doc):
            if lay.data is None:
                continue
            f = cdir / f"{lay.id}.vtp"
            if str(f) not in lay.cached or not f.exists():
                cdir.mkdir(parents=True, exist_ok=True)
                atomic_write(f, lay.data.save)
                lay.cached.add(str(f))
            files[lay.id] = f.name
        data["layer_cache"] = {"folder": cdir.name, "files": files}
    atomic_write_text(path, services.to_json(data))
    return path


def load(path: str | os.PathLike) -> dict:
    """Read and check a project file; resolve the mesh path (absolute, else relative)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        from stelaevis._core.errors import MeshFileError

        raise MeshFileError(path, f"cannot read the project file: {exc}",
                            "choose a .stelaevis.json file written by stelaevis-gui") from exc
    if data.get("format") != FORMAT:
        from stelaevis._core.errors import MeshFileError

        raise MeshFileError(path, "not a stelaevis project file",
                            "choose a .stelaevis.json file written by stelaevis-gui")
    mesh = data.get("mesh", {})
    candidates = [mesh.get("path")]
    if mesh.get("relative_path"):
        candidates.append(str(path.parent / mesh["relative_path"]))
    resolved = next((c for c in candidates if c and os.path.exists(c)), None)
    data["mesh"]["resolved_path"] = resolved
    cache = data.get("layer_cache") or {}
    folder = path.parent / cache.get("folder", cache_dir(path).name)
    data["layer_files"] = {lid: str(folder / name) for lid, name in
                           cache.get("files", {}).items() if (folder / name).exists()}
    return data


def restore_layers(data: dict, doc: Document) -> list[Layer]:
    """Layers of ``data`` with their cached arrays loaded.

    Those without a cache have ``data=None`` (the caller recomputes them).
    """
    out = []
    files = data.get("layer_files", {})
    for d in data.get("layers", []):
        lay = Layer.from_dict(d)
        f = files.get(lay.id)
        if f is not None:
            try:
                lay.data = pv.read(f)
                lay.cached.add(f)
            except Exception:  # noqa: BLE001 - a damaged cache is recomputed
                lay.data = None
        out.append(lay)
    return out


def restore_sections(data: dict) -> list[SectionLine]:
    return [SectionLine.from_dict(d) for d in data.get("sections", [])]
