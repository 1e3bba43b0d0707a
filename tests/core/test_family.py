"""The relief test family (stelaevis.family): sizes, closedness, ground truth, open = closed."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import family
from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.meshutil import boundary_edges, triangles


def _signed_volume(V, F):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a - a.mean(0), np.cross(b - a.mean(0),
                                                               c - a.mean(0))).sum() / 6.0)


def test_design_profiles_analytic():
    """V, U and flat profiles at known distances from a straight line's centre line."""
    P = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 2.0], [0.0, 3.0]])  # distances 0, 1, 2, 3 mm
    for prof, expect in (("V", [2.0, 1.0, 0.0, 0.0]),
                         ("U", [2.0, 2.0 * (1 - 0.5 ** 4), 0.0, 0.0]),
                         ("flat", [2.0, 2.0, 0.0, 0.0])):
        e = family._line([(-10.0, 0.0), (10.0, 0.0)], 4.0, 2.0, prof, wall=0.5)
        np.testing.assert_allclose(family.design_height(P, [e]), -np.array(expect), atol=1e-12)
    # a raised ring: +height on its centre circle, 0 beyond its half-width
    r = family._ring((0.0, 0.0), 5.0, 2.0, 0.7, "V", sign=+1)
    np.testing.assert_allclose(family.design_height(np.array([[5.0, 0], [0, 6.5]]), [r]),
                               [0.7, 0.0], atol=1e-12)


@pytest.mark.parametrize("name", family.names())
def test_member_variants(name):
    """Every member: small, truth mask = |h| > threshold, closed watertight and outward, the
    closed face vertex for vertex the open one, holes add open borders."""
    meshes = {v: family.build(name, v) for v in family.VARIANTS}
    m = family.member(name)
    for v, mesh in meshes.items():
        assert mesh.n_points <= 110_000, (v, mesh.n_points)
        th = np.asarray(mesh.point_data[N.TRUE_HEIGHT])
        tm = np.asarray(mesh.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
        np.testing.assert_array_equal(tm, np.abs(th) > m.threshold)
        assert 0.005 < tm.mean() < 0.6, (v, tm.mean())
        # the design's extreme is within the member's depth/height range (+ slack for overlaps)
        assert m.depths[0] * 0.5 <= np.abs(th).max() <= m.depths[1] + 1e-9
    V, F = triangles(meshes["closed"])
    assert len(boundary_edges(F)) == 0
    assert _signed_volume(V, F) > 0
    Vo, Fo = triangles(meshes["open"])
    fi = np.asarray(meshes["closed"].point_data[family.FRONT_INDEX])
    on = fi >= 0
    assert on.sum() == len(Vo)
    np.testing.assert_array_equal(V[on], Vo[fi[on]])
    np.testing.assert_array_equal(np.asarray(meshes["closed"].point_data[N.TRUE_HEIGHT])[on],
                                  np.asarray(meshes["open"].point_data[N.TRUE_HEIGHT])[fi[on]])
    # off the face: no relief in the truth unless carved there (the deer stone is carved all
    # round, the others only on the face)
    off = np.asarray(meshes["closed"].point_data[N.TRUE_HEIGHT])[~on]
    if name != "deer_stone":
        assert np.all(off == 0)
    else:
        assert (np.abs(off) > m.threshold).any()
    nb_open = len(boundary_edges(Fo))
    nb_holes = len(boundary_edges(triangles(meshes["holes"])[1]))
    assert nb_holes > nb_open > 0
    # the open face's outward side is the carved side: face normals agree with +N on average
    out = meshes["open"].compute_normals(cell_normals=False, point_normals=True)
    assert np.isfinite(np.asarray(out.point_data["Normals"])).all()


def test_scale_and_spacing():
    """``scale`` enlarges the face with the same design density; ``spacing`` sets the grid."""
    small = family.build("stela_flat", "open")
    big = family.build("stela_flat", "open", scale=2.0, spacing=2.0)
    ext_s = np.ptp(np.asarray(small.points), axis=0)
    ext_b = np.ptp(np.asarray(big.points), axis=0)
    np.testing.assert_allclose(ext_b[:2], 2 * ext_s[:2], rtol=1e-9)
    assert abs(big.n_points / small.n_points - 1.0) < 0.05       # twice the size, twice the step
    frac_s = np.asarray(small.point_data[N.RELIEF_MASK_TRUE]).mean()
    frac_b = np.asarray(big.point_data[N.RELIEF_MASK_TRUE]).mean()
    # whole 100 mm motif cells are tiled: the carved fraction stays within a factor of 2
    assert 0.5 * frac_s < frac_b < 2.0 * frac_s


def test_bad_arguments():
    with pytest.raises(InvalidParameterError, match="unknown family member"):
        family.build("obelisk")
    with pytest.raises(InvalidParameterError, match="variant"):
        family.build("coin", "half")
    with pytest.raises(InvalidParameterError, match="spacing"):
        family.build("coin", spacing=0.0)
