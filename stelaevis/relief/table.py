"""The region table (one row of figures per relief region) and the extraction's field data.

:func:`region_table` measures each region (area up to the threshold contour, mean and maximum
height or depth, volume, centroid, bounding box); :func:`extract_relief
<stelaevis.relief.extract_relief>` records it and its ``relief_info`` as JSON field data, read
back by :func:`relief_table` and :func:`relief_info`; :func:`write_relief_table` writes the
table as CSV or JSON (:func:`stelaevis.documents.write_table`).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import meshutil
from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError
from stelaevis.documents.tables import write_table

if TYPE_CHECKING:
    import pyvista as pv

TABLE_KEY = N.RELIEF_TABLE      # field data: JSON list of region rows
INFO_KEY = N.RELIEF_INFO        # field data: JSON dict (threshold, kind, scales, components)


def contour_fraction(s: np.ndarray) -> np.ndarray:
    """Fraction of each triangle where the linear interpolant of ``s`` (M, 3) is > 0."""
    v = np.sort(s, axis=1)
    v0, v1, v2 = v[:, 0], v[:, 1], v[:, 2]
    frac = np.where(v0 > 0, 1.0, 0.0)
    one_below = (v0 <= 0) & (v1 > 0)
    two_below = (v1 <= 0) & (v2 > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        f1 = 1.0 - v0 ** 2 / ((v1 - v0) * (v2 - v0))
        f2 = v2 ** 2 / ((v2 - v0) * (v2 - v1))
    frac = np.where(one_below, f1, frac)
    frac = np.where(two_below, f2, frac)
    return np.clip(np.nan_to_num(frac, nan=0.5), 0.0, 1.0)


def region_areas(V, F, h, region, tau, kind, k, face_areas=None):
    """Area of each region up to the threshold contour of the piecewise-linear height.

    Faces inside a region count whole; a face that straddles the region's border counts the part
    where the linear height is beyond ``tau`` (when its vertices' labels agree with the
    threshold), else the share of its vertices in the region. This removes the half-ring bias of
    summing vertex areas. ``face_areas``: ``meshutil.face_areas(V, F)`` if already made.
    """
    fa = meshutil.face_areas(V, F) if face_areas is None else face_areas
    rf = region[F]
    inr = rf >= 0
    cnt = inr.sum(axis=1)
    fid = rf.max(axis=1)
    A = np.bincount(fid[cnt == 3], weights=fa[cnt == 3], minlength=k).astype(float)  # int if none
    mixed = (cnt > 0) & (cnt < 3)
    if mixed.any():
        frac = cnt[mixed] / 3.0
        if tau is not None:
            sgn = -1.0 if kind == "sunken" else 1.0
            sv = sgn * (h[F[mixed]] - tau)
            agree = np.all((sv > 0) == inr[mixed], axis=1)
            frac = np.where(agree, contour_fraction(sv), frac)
        A += np.bincount(fid[mixed], weights=fa[mixed] * frac, minlength=k)
    return A


def region_table(V, F, h, areas, region, kind, tau, face_areas=None):
    """One row of figures per region (vectorised over regions).

    ``face_areas``: ``meshutil.face_areas(V, F)``, when the caller has them.
    """
    k = int(region.max()) + 1
    if k <= 0:
        return []
    sel = region >= 0
    r = region[sel]
    a = areas[sel]
    sign = -1.0 if kind == "sunken" else 1.0
    mag = sign * h[sel]                     # height (raised) or depth (sunken), mm
    A = region_areas(V, F, h, region, tau, kind, k, face_areas)
    va = np.bincount(r, weights=a, minlength=k)
    vol = np.bincount(r, weights=a * mag, minlength=k)
    cnt = np.bincount(r, minlength=k)
    mx = np.full(k, -np.inf)
    np.maximum.at(mx, r, mag)
    P = V[sel]
    lo = np.full((k, 3), np.inf)
    hi = np.full((k, 3), -np.inf)
    for d in range(3):
        np.minimum.at(lo[:, d], r, P[:, d])
        np.maximum.at(hi[:, d], r, P[:, d])
    cen = np.stack([np.bincount(r, weights=a * P[:, d], minlength=k) for d in range(3)], 1)
    cen /= np.maximum(va, 1e-300)[:, None]
    rows = []
    for i in range(k):
        rows.append({
            "region": i, "kind": kind, "n_vertices": int(cnt[i]),
            "area_mm2": float(A[i]),
            "mean_mm": float(vol[i] / max(va[i], 1e-300)), "max_mm": float(mx[i]),
            "volume_mm3": float(vol[i]),
            "centroid_x": float(cen[i, 0]), "centroid_y": float(cen[i, 1]),
            "centroid_z": float(cen[i, 2]),
            "xmin": float(lo[i, 0]), "xmax": float(hi[i, 0]),
            "ymin": float(lo[i, 1]), "ymax": float(hi[i, 1]),
            "zmin": float(lo[i, 2]), "zmax": float(hi[i, 2]),
        })
    return rows


#: the CSV's columns; ``height_uncertainty_mm``: the median |error| that filling the region's
#: base from its surroundings costs, measured on the scan (:mod:`stelaevis.relief.uncertainty`;
#: empty for the mixture cut)
TABLE_COLUMNS = ["region", "kind", "n_vertices", "area_mm2", "mean_mm", "max_mm",
                 "height_uncertainty_mm", "volume_mm3", "centroid_x", "centroid_y", "centroid_z",
                 "xmin", "xmax", "ymin", "ymax", "zmin", "zmax"]


def relief_table(mesh: pv.PolyData) -> list[dict]:
    """The region table recorded by :func:`extract_relief` on its output mesh.

    One dict per connected region (numbered by decreasing size): ``area_mm2``; ``mean_mm`` and
    ``max_mm`` (height above the base for raised relief, depth below it for sunken relief);
    ``volume_mm3`` = sum of vertex area x |height|; centroid and bounding box (mm).

    Parameters
    ----------
    mesh : pyvista.PolyData
        The output of :func:`extract_relief`.

    Returns
    -------
    list of dict
        The rows.

    Raises
    ------
    InvalidParameterError
        The mesh has no relief table.
    """
    table = N.read_json(mesh, TABLE_KEY)
    if table is None:
        raise InvalidParameterError("mesh has no relief table: run extract_relief(mesh) first")
    return table


def relief_info(mesh: pv.PolyData) -> dict:
    """Threshold, kind, mixture parameters, scales and solver figures of an extraction.

    Parameters
    ----------
    mesh : pyvista.PolyData
        The output of :func:`extract_relief`.

    Returns
    -------
    dict
        The figures (JSON-ready).

    Raises
    ------
    InvalidParameterError
        The mesh has no relief info.
    """
    info = N.read_json(mesh, INFO_KEY)
    if info is None:
        raise InvalidParameterError("mesh has no relief info: run extract_relief(mesh) first")
    return info


def write_relief_table(table_or_mesh: list[dict] | pv.PolyData, path: str | os.PathLike, *,
                       overwrite: bool = False) -> str:
    """Write the region table as CSV (``.csv``) or JSON (``.json``, with provenance).

    Parameters
    ----------
    table_or_mesh : list of dict or pyvista.PolyData
        The rows of :func:`relief_table`, or the output mesh of :func:`extract_relief`.
    path : str or os.PathLike
        ``.csv`` or ``.json``.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    str
        The path written (by :func:`stelaevis.documents.write_table`).

    Raises
    ------
    InvalidParameterError
        Another extension, or a mesh without a relief table.
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    mesh = None
    if isinstance(table_or_mesh, list):
        table = table_or_mesh
    else:
        mesh = table_or_mesh
        table = relief_table(mesh)

    def meta() -> dict:
        from stelaevis._core import provenance

        doc = {}
        if mesh is not None:
            doc["provenance"] = provenance.record(mesh)
            try:
                doc["info"] = relief_info(mesh)
            except InvalidParameterError:
                pass
        return doc

    return write_table(table, path, columns=TABLE_COLUMNS, key="regions", meta=meta,
                       overwrite=overwrite)
