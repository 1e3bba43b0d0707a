"""Non-manifold meshes: clean repairs them for the solvers; distances always answer.

Ground truth: a flat 20 mm plane with a fin standing on a line of its edges (every edge of
that line has three faces), and two flat squares touching at one corner (a vertex on two
boundary loops, as in the coin scan of issue 16). On a plane the geodesic is the straight
line; through the touching corner it is the sum of the two straight legs.
"""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv

from stelaevis import synthetic
from stelaevis._core import meshutil, provenance
from stelaevis._core.errors import IllPosedError, InvalidMeshError
from stelaevis.io import clean, validate
from stelaevis.measure import measurements as M


def finned_plane(size=20.0, spacing=0.5, fin=3.0):
    """A plane (with a hole) and a fin on its edges along x = 0: those edges have 3 faces."""
    p = synthetic.punch_holes(synthetic.plane(size=size, spacing=spacing),
                              [(6.0, 6.0, 0.0)], 1.6)
    V, F = meshutil.triangles(p)
    V = np.asarray(V, float)
    line = np.flatnonzero(np.isclose(V[:, 0], 0.0))
    line = line[np.argsort(V[line, 1])]
    n = len(V)
    top = V[line] + [0.0, 0.0, fin]
    quads = [[line[k], line[k + 1], n + k + 1, n + k] for k in range(len(line) - 1)]
    Ff = np.array([[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads])
    return pv.PolyData.from_regular_faces(np.vstack([V, top]), np.vstack([F, Ff])), len(line) - 1


def bowtie(size=10.0, spacing=0.5):
    """Two squares touching at one corner c = (size/2, size/2, 0); returns mesh and c."""
    q = synthetic.plane(size=size, spacing=spacing)
    V, F = meshutil.triangles(q)
    V = np.asarray(V, float)
    c = np.array([size / 2, size / 2, 0.0])
    ic = int(np.argmin(np.linalg.norm(V - c, axis=1)))
    W = 2 * c - V                        # the point reflection through the corner
    G = F[:, [0, 2, 1]] + len(V)         # reflected, so the orientation stays upward
    G[G == len(V) + ic] = ic             # the two squares share the corner vertex
    keep = np.ones(2 * len(V), bool)
    keep[len(V) + ic] = False
    new = np.cumsum(keep) - 1
    mesh = pv.PolyData.from_regular_faces(np.vstack([V, W])[keep], new[np.vstack([F, G])])
    return mesh, c


def _vertex(mesh, p):
    return int(np.argmin(np.linalg.norm(np.asarray(mesh.points) - p, axis=1)))


def test_validate_counts_non_manifold_edges_and_vertices():
    fin, n_fin_edges = finned_plane()
    r = validate(fin)
    assert r.n_non_manifold_edges == n_fin_edges
    assert r.n_non_manifold_vertices > 0 and not r.is_clean and r.needs_cleaning
    bt, _ = bowtie()
    r = validate(bt)
    assert r.n_non_manifold_edges == 0 and r.n_non_manifold_vertices == 1
    assert not r.is_clean and "non-manifold vertices" in str(r)


def test_exact_geodesic_falls_back_to_heat_and_says_so():
    fin, _ = finned_plane()
    a, b = np.array([-8.0, -7.0, 0.0]), np.array([8.0, 4.0, 0.0])   # across the fin's foot
    ia, ib = _vertex(fin, a), _vertex(fin, b)
    truth = float(np.linalg.norm(fin.points[ib] - fin.points[ia]))  # flat: the straight line
    with pytest.raises(InvalidMeshError, match="rejected"):
        M.geodesic_distance(fin, ia, ib, fallback=False)
    g = M.geodesic_distance(fin, ia, ib)
    assert g.inputs["method"] == "exact" and g.inputs["method_used"] == "heat"
    assert "fallback" in g.method and "heat method" in g.method
    assert "duplicate edge" in g.extra["fallback_reason"]
    # the heat method's own error on this open grid (the same plane without the fin: its
    # boundary conditions, ~2 % at 40 edges), plus at most 1.5 % for the fin's leak
    plain = synthetic.punch_holes(synthetic.plane(size=20.0, spacing=0.5),
                                  [(6.0, 6.0, 0.0)], 1.6)
    ja, jb = _vertex(plain, a), _vertex(plain, b)
    base = M.geodesic_distance(plain, ja, jb, method="heat", path=False).value / truth - 1
    assert abs(g.value / truth - 1) <= abs(base) + 0.015
    # the path drawn is the shortest one along the edges: at least the straight line
    P = g.extra["path"]
    np.testing.assert_allclose(P[0], fin.points[ia]) and np.testing.assert_allclose(
        P[-1], fin.points[ib])
    assert truth <= g.extra["path_length"] <= truth * 1.09     # grid paths: ≤ 8.2 % longer
    assert "Dijkstra" in g.extra["path_kind"]
    # the straight line never needs a solver
    e = M.euclidean_distance(fin, ia, ib)
    assert e.value == pytest.approx(truth, rel=1e-12)


def test_fallback_through_a_vertex_on_two_boundary_loops():
    bt, c = bowtie()
    a, b = c + [-5.0, -10.0, 0.0], c + [5.0, 10.0, 0.0]       # one point on each square
    ia, ib = _vertex(bt, a), _vertex(bt, b)
    legs = float(np.linalg.norm(bt.points[ia] - c) + np.linalg.norm(bt.points[ib] - c))
    with pytest.raises(InvalidMeshError, match="boundary"):
        M.geodesic_distance(bt, ia, ib, fallback=False)
    g = M.geodesic_distance(bt, ia, ib)
    assert g.inputs["method_used"] == "heat" and "boundary" in g.extra["fallback_reason"]
    assert g.value == pytest.approx(legs, rel=0.02)     # measured 0.5 %
    # the edge path passes through the shared corner: the only way across
    P = g.extra["path"]
    assert np.min(np.linalg.norm(P - c, axis=1)) < 1e-12
    assert g.extra["path_length"] >= legs * (1 - 1e-12)


def test_clean_repairs_non_manifold_so_the_exact_solver_accepts_it():
    fin, n_fin_edges = finned_plane()
    fixed = clean(fin)
    r = validate(fixed)
    assert r.is_clean, str(r)
    assert r.n_non_manifold_edges == 0 and r.n_non_manifold_vertices == 0
    assert r.n_faces == fin.n_faces                  # split, nothing removed
    stats = provenance.history(fixed)[-1]["parameters"]
    assert stats["split_vertices"] == n_fin_edges + 1     # the fin's foot, split off
    assert stats["dropped_non_manifold_faces"] == 0
    a, b = np.array([-8.0, -7.0, 0.0]), np.array([8.0, 4.0, 0.0])
    ia, ib = _vertex(fixed, a), _vertex(fixed, b)
    truth = float(np.linalg.norm(fixed.points[ib] - fixed.points[ia]))
    g = M.geodesic_distance(fixed, ia, ib)
    assert g.inputs["method_used"] == "exact" and "fallback" not in g.extra
    assert g.value == pytest.approx(truth, rel=1e-9)         # the exact geodesic on a plane
    # a bowtie is split into its two squares: no surface path joins them any more
    bt, c = bowtie()
    fixed = clean(bt)
    r = validate(fixed)
    assert r.is_clean and r.n_vertex_components == 2 and r.n_vertices == bt.n_points + 1
    with pytest.raises(IllPosedError, match="different connected pieces"):
        M.geodesic_distance(fixed, c + [-5.0, -10.0, 0.0], c + [5.0, 10.0, 0.0])
    assert validate(clean(fixed)).is_clean                   # cleaning again keeps it so


def test_clean_removes_faces_an_edge_has_beyond_two_and_repeated_faces():
    # a third face on an edge of a sphere, sharing a second edge (a, far) with the sphere: the
    # fin is joined to the sphere around a, so splitting alone cannot free it
    s = synthetic.sphere(R=5.0, spacing=1.0)
    V, F = meshutil.triangles(s)
    F = np.asarray(F)
    a, b = F[0, 0], F[0, 1]
    ring_a = np.unique(F[(F == a).any(1)])
    ring_b = np.unique(F[(F == b).any(1)])
    far = int(np.setdiff1d(ring_a, np.concatenate([ring_b, F[0]]))[0])   # a's neighbour only
    F2 = np.vstack([F, [[a, b, far]], F[5][[0, 2, 1]]])     # a fin and a repeated face
    mesh = pv.PolyData.from_regular_faces(np.asarray(V, float), F2)
    assert validate(mesh).n_non_manifold_edges >= 1
    fixed = clean(mesh)
    r = validate(fixed)
    assert r.is_clean, str(r)
    stats = provenance.history(fixed)[-1]["parameters"]
    assert stats["dropped_duplicate_faces"] == 1
    assert stats["split_vertices"] + stats["dropped_non_manifold_faces"] >= 1
