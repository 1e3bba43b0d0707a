"""stelaevis.measure.orientation: long axis up, flat base down, carved side to the front."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from scipy.spatial.transform import Rotation

from stelaevis import samples, synthetic
from stelaevis._core import names
from stelaevis._core.errors import InvalidParameterError
from stelaevis.measure.orientation import frame_of, orient, orientation

# An axis found from a mesh of 1-2 mm edges: the PCA axis of a 60 x 100 mm slab moves by
# ~(carving volume asymmetry / second moment) < 1e-3 rad; 0.999 = cos(2.6°) leaves room.
COS_TOL = 0.999


def _rotation(seed):
    return Rotation.random(random_state=seed).as_matrix()


def _carved_slab(open_=False, holes=False):
    """60 x 100 mm face with three V-grooves (2 mm deep) on +z, 20 mm thick; y is the long axis."""
    def fn(x, y):
        z = np.zeros_like(x)
        for y0 in (-25.0, 0.0, 25.0):
            z -= 2.0 * np.clip(1.0 - np.abs(y - y0) / 3.0, 0.0, None) * (np.abs(x) < 20)
        return z

    top = synthetic.height_field(fn, size=(60.0, 100.0), spacing=1.0)
    if holes:
        top = synthetic.punch_holes(top, [[22.0, 40.0], [-22.0, 40.0], [0.0, -38.0]], 4.0)
    if open_:
        return top
    return synthetic.slab(top, 20.0, back_spacing=2.0)


_SHIFT = np.array([13.0, -7.0, 250.0])


def _moved(mesh, R, t=_SHIFT):
    out = mesh.copy()
    out.points = np.asarray(mesh.points) @ R.T + np.asarray(t)
    return out


def _tapered_prism(seed=3):
    """A hexagonal frustum 120 mm tall: flat base of radius 30 mm, flat top of radius 10 mm."""
    k = np.arange(6) * np.pi / 3
    bot = np.column_stack([30 * np.cos(k), 30 * np.sin(k), np.zeros(6)])
    top = np.column_stack([10 * np.cos(k), 10 * np.sin(k), np.full(6, 120.0)])
    V = np.vstack([bot, top, [[0, 0, 0], [0, 0, 120.0]]])
    F = []
    for i in range(6):
        j = (i + 1) % 6
        F += [[i, j, 6 + j], [i, 6 + j, 6 + i], [12, j, i], [13, 6 + i, 6 + j]]
    m = pv.PolyData.from_regular_faces(V, np.array(F)).subdivide(3, "linear")
    return m.clean()


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("variant", ["closed", "open", "holes"])
def test_carved_slab_rotated_front_is_the_carved_face(seed, variant):
    R = _rotation(seed)
    mesh = _moved(_carved_slab(open_=variant != "closed", holes=variant == "holes"), R)
    o = orientation(mesh)
    carved, long_axis = R @ [0, 0, 1.0], R @ [0, 1.0, 0]
    assert np.dot(o.front, carved) > COS_TOL
    assert abs(np.dot(o.up, long_axis)) > COS_TOL
    assert o.front_source == "relief"
    assert o.front_margin > 3.0           # the carved face stands out from the others
    R_out = o.rotation
    np.testing.assert_allclose(R_out @ R_out.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R_out) == pytest.approx(1.0, abs=1e-12)
    # extents along right, up, front: 60, 100 and 20 (+2 of the grooves) mm, or ~2 when open
    assert o.extent[0] == pytest.approx(60.0, abs=0.5)
    assert o.extent[1] == pytest.approx(100.0, abs=0.5)
    assert o.extent[2] == pytest.approx(22.0 if variant == "closed" else 2.0, abs=0.5)


def test_tapered_prism_stands_on_its_flat_base():
    R = _rotation(7)
    mesh = _moved(_tapered_prism(), R, t=(-40.0, 5.0, 3.0))
    o = orientation(mesh)
    assert o.up_source == "base"
    np.testing.assert_allclose(o.up, R @ [0, 0, 1.0], atol=1e-9)   # exact: the base normal
    base = o.base
    assert base is not None and base["end"] == "bottom"
    # base: the regular hexagon of radius 30 mm, area 3√3/2 · 30²; it is all the footprint.
    # Measured 2e-8 off: the rotation and the area sums in float64 over ~600 subdivided
    # faces; 1e-6 is 50 x that and far below a missed face (1/384 of the base)
    assert base["flat_area_mm2"] == pytest.approx(1.5 * np.sqrt(3) * 900.0, rel=1e-6)
    assert base["fraction"] == pytest.approx(1.0, abs=1e-6)
    top = [b for b in o.bases if b["end"] == "top"][0]
    assert top["fraction"] == pytest.approx(1 / 9, rel=1e-6)   # (10 / 30)² of the footprint


def test_prism_upside_down_and_open_base_falls_back():
    R = _rotation(11)
    m = _tapered_prism()
    V, F = np.asarray(m.points), np.asarray(m.regular_faces)
    keep = ~(V[F][:, :, 2] < 1e-9).all(axis=1)         # remove the base: an open mesh
    open_ = pv.PolyData.from_regular_faces(V, F[keep]).clean()
    o = orientation(_moved(open_, R))
    assert o.up_source != "base"                       # the small top alone is no base
    assert abs(np.dot(o.up, R @ [0, 0, 1.0])) > COS_TOL


def test_overrides_are_used_and_recorded():
    R = _rotation(5)
    mesh = _moved(_carved_slab(), R)
    auto = orientation(mesh)
    flipped = orientation(mesh, up=-np.asarray(auto.up), front=auto.front)
    assert flipped.up_source == "given" and flipped.front_source == "given"
    np.testing.assert_allclose(flipped.up, -np.asarray(auto.up), atol=1e-12)
    np.testing.assert_allclose(flipped.right, -np.asarray(auto.right), atol=1e-12)
    assert flipped.parameters["up"] == pytest.approx(list(-np.asarray(auto.up)))
    # a rotation of the front by 90° about up: front = the old right
    turned = orientation(mesh, up=auto.up, front=auto.right)
    np.testing.assert_allclose(turned.front, auto.right, atol=1e-12)
    with pytest.raises(InvalidParameterError, match="parallel"):
        orientation(mesh, front=auto.up, up=auto.up)
    with pytest.raises(InvalidParameterError, match="non-zero"):
        orientation(mesh, up=(0, 0, 0))
    with pytest.raises(InvalidParameterError, match="not a point array"):
        orientation(mesh, layer="nope")


def test_layer_score_picks_the_face_of_largest_spread():
    R = _rotation(9)
    mesh = _moved(_carved_slab(), R)
    P = (np.asarray(mesh.points) - _SHIFT) @ R        # back in slab coordinates
    # a layer that varies only on the back (z < -10): the layer score must choose the back
    mesh.point_data["spread"] = np.where(P[:, 2] < -10.0, np.sin(P[:, 0] / 3.0), 0.0)
    o = orientation(mesh, layer="spread")
    assert np.dot(o.front, R @ [0, 0, -1.0]) > COS_TOL
    assert o.parameters["layer"] == "spread"


def test_orient_moves_the_mesh_into_the_frame():
    R = _rotation(4)
    src = _carved_slab()
    mesh = _moved(src, R)
    out = orient(mesh)
    P = np.asarray(out.points)
    rec = frame_of(out)
    assert rec is not None and rec.front_source == "relief"
    np.testing.assert_allclose(P, (np.asarray(mesh.points) - rec.center) @ rec.rotation.T,
                               atol=1e-9)
    # the carved patch (the slab's first vertices) is the front: z' within 2 mm (the
    # grooves' depth) of the largest z', the back 20 mm behind it
    n_top = 61 * 101
    assert P[:n_top, 2].min() > P[:, 2].max() - 2.0 - 1e-6
    assert P[n_top:, 2].min() < P[:, 2].max() - 20.0
    assert np.ptp(P[:, 1]) == pytest.approx(100.0, abs=0.5)      # the long axis is y
    assert names.read_json(out, names.HISTORY)[-1]["operation"] == "orient"


def test_sample_stela_is_already_upright():
    for name in ("stela_closed", "stela_open"):
        o = orientation(samples.load(name))
        assert np.dot(o.up, [0, 1.0, 0]) > COS_TOL, name
        assert np.dot(o.front, [0, 0, 1.0]) > COS_TOL, name
