"""Relief edges and line-drawing export (§B2, §B3) on analytic surfaces."""

from __future__ import annotations

import re

import numpy as np
import pytest

from stelaevis import synthetic as syn
from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError, MeshFileError
from stelaevis.dor.edges import (
    _line_cells,
    filter_segments,
    lines_to_svg,
    relief_edges,
    typical_spacing,
    write_lines,
)


def _length(lines):
    P = np.asarray(lines.points)
    return sum(np.linalg.norm(np.diff(P[c], axis=0), axis=1).sum() for c in _line_cells(lines))


def _band_cylinder(with_band: bool, noise: float = 0.0, R=20.0, depth=0.5):
    """Open tube R with an engraved band between z = 15 and 25 (sigmoid walls, s = 0.6 mm)."""
    c = syn.cylinder(R, 40.0, spacing=0.4, capped=False, noise=noise, seed=5)
    P = np.asarray(c.points).copy()
    z = P[:, 2]

    def sg(x):
        return 1.0 / (1.0 + np.exp(-x))

    prof = sg((z - 15) / 0.6) - sg((z - 25) / 0.6) if with_band else 0 * z
    P[:, :2] *= ((R - depth * prof) / R)[:, None]
    c.points = P
    return c


@pytest.fixture(scope="module")
def step():
    return syn.smoothed_step(h=1.0, s=1.0, size=20.0, spacing=0.25)


def test_smoothed_step_one_line_at_inflection(step):
    lines = relief_edges(step, base_scale=60.0)
    P = np.asarray(lines.points)
    assert lines.n_lines == 1
    assert np.abs(P[:, 0]).max() < 0.25                     # within one edge length of x = 0
    assert _length(lines) > 19.0                             # spans the 20 mm patch
    assert N.EDGE_STRENGTH in lines.point_data.keys()
    # C = −z''' = h/(8 s³) at the inflection
    assert np.median(lines[N.EDGE_STRENGTH]) == pytest.approx(0.125, rel=0.25)


def test_step_line_with_the_fast_estimator(step):
    lines = relief_edges(step, base_scale=60.0, method="rusinkiewicz")
    assert lines.n_lines == 1 and np.abs(np.asarray(lines.points)[:, 0]).max() < 0.25


def test_demarcating_on_step_and_noisy_step(step):
    d = relief_edges(step, kind="demarcating")
    assert d.n_lines == 1 and np.abs(np.asarray(d.points)[:, 0]).max() < 0.25
    noisy = syn.smoothed_step(h=1.0, s=1.0, size=20.0, spacing=0.25, noise=0.005, seed=1)
    lines = relief_edges(noisy, radius=1.5, base_scale=60.0)
    P = np.asarray(lines.points)
    assert _length(lines) > 15.0
    assert np.median(np.abs(P[:, 0])) < 0.25


@pytest.mark.slow
def test_band_on_cylinder_gives_both_borders_and_plain_cylinder_none():
    for noise in (0.0, 0.01):
        lines = relief_edges(_band_cylinder(True, noise))
        z = np.asarray(lines.points)[:, 2]
        for border in (15.0, 25.0):
            near = np.abs(z - border) < 1.0
            assert near.sum() > 0.8 * 2 * np.pi * 20 / 0.4, (noise, border)
        plain = relief_edges(_band_cylinder(False, noise))
        assert plain.n_points == 0, noise


def test_valleys_at_groove_bottom_ridges_on_shoulders():
    g = syn.gaussian_groove(depth=1.0, sigma=2.0, size=30.0, spacing=0.25)
    v = relief_edges(g, kind="valleys")
    assert v.n_points > 0 and np.abs(np.asarray(v.points)[:, 0]).max() < 0.25
    r = relief_edges(g, kind="ridges")
    x = np.abs(np.asarray(r.points)[:, 0])
    # maxima of κ = −z'' at |x| = √3 σ
    assert r.n_points > 0 and np.abs(np.median(x) - np.sqrt(3) * 2.0) < 0.3


def test_line_on_step_with_hole(step):
    holed = syn.punch_holes(step, [[5.0, 5.0]], 1.5)
    lines = relief_edges(holed, base_scale=60.0)
    assert np.abs(np.asarray(lines.points)[:, 0]).max() < 0.25
    assert _length(lines) > 19.0


def test_write_lines_vtp_obj(tmp_path, step):
    import pyvista as pv

    lines = relief_edges(step, base_scale=60.0)
    vtp = write_lines(lines, tmp_path / "l.vtp")
    back = pv.read(vtp)
    assert back.n_points == lines.n_points and N.EDGE_STRENGTH in back.point_data.keys()
    obj = write_lines(lines, tmp_path / "l.obj")
    text = open(obj).read()
    assert text.count("\nv ") + text.startswith("v ") == lines.n_points
    assert text.count("\nl ") == lines.n_lines
    with pytest.raises(MeshFileError, match="vtp"):
        write_lines(lines, tmp_path / "l.stl")
    with pytest.raises(MeshFileError, match="exists"):
        write_lines(lines, tmp_path / "l.obj", overwrite=False)


def _svg_polylines(text):
    out = []
    for m in re.finditer(r'<polyline points="([^"]+)"', text):
        out.append(np.array([[float(v) for v in p.split(",")] for p in m.group(1).split()]))
    return out


def test_svg_true_scale(tmp_path):
    import pyvista as pv

    pts = np.c_[np.linspace(0, 50, 11), np.zeros(11), np.zeros(11)]
    line = pv.PolyData(pts, lines=np.r_[11, np.arange(11)])
    line.point_data[N.EDGE_STRENGTH] = np.ones(11)
    for scale in (1.0, 0.5):
        path = lines_to_svg(line, tmp_path / f"a{scale}.svg", view=[0, 0, -1], up=[0, 1, 0],
                            scale=scale, scale_bar=False)
        text = open(path).read()
        (poly,) = _svg_polylines(text)
        assert np.linalg.norm(poly[-1] - poly[0]) == pytest.approx(50.0 * scale, abs=1e-3)
        w = float(re.search(r'width="([0-9.]+)mm"', text).group(1))
        vb = [float(v) for v in re.search(r'viewBox="([^"]+)"', text).group(1).split()]
        assert w == pytest.approx(vb[2])                    # one user unit = 1 mm on paper
        assert w == pytest.approx(50.0 * scale + 2 * 5.0, abs=1e-3)


def test_svg_of_step_front_view_and_back_culling(tmp_path, step):
    lines = relief_edges(step, base_scale=60.0)
    text = open(lines_to_svg(lines, tmp_path / "s.svg", mesh=step)).read()
    polys = _svg_polylines(text)
    assert polys and "mm</text>" in text
    # from behind, the surface normals face away: everything is culled
    back = open(lines_to_svg(lines, tmp_path / "b.svg", view="back", mesh=step)).read()
    assert not _svg_polylines(back)


def test_parameter_errors(step):
    with pytest.raises(InvalidParameterError, match="kind"):
        relief_edges(step, kind="contours")
    with pytest.raises(InvalidParameterError, match="hysteresis"):
        relief_edges(step, hysteresis=(1.0, 0.5))
    with pytest.raises(InvalidParameterError, match="threshold"):
        relief_edges(step, threshold=-1)


@pytest.mark.slow
def test_stela_lines_follow_the_carvings():
    from scipy.spatial import cKDTree

    from stelaevis import samples

    m = samples.load("stela_open")
    top = m.extract_points(np.asarray(m.points)[:, 1] > 0.0, adjacent_cells=False)
    top = top.extract_surface(algorithm="dataset_surface").triangulate()
    lines = relief_edges(top)
    P = np.asarray(lines.points)
    Q = np.asarray(top.points)
    carved = np.asarray(top.point_data[N.CARVED_MASK]) > 0
    d, _ = cKDTree(Q[carved]).query(P)
    assert np.mean(d < 4.0) > 0.9                 # the lines lie on the carvings' borders
    # every carving of the upper half (two rings, the arc and its strokes) gets lines
    cid = np.asarray(top.point_data["carving_id"])
    _, near = cKDTree(Q).query(P)
    for k in (1, 2):
        assert (cid[near] == k).sum() > 50, k
    # both rings (centres at x ≈ −60 and x ≈ +70, y ≈ 120-130) are outlined
    ring = P[cid[near] == 1]
    assert (ring[:, 0] < 0).sum() > 50 and (ring[:, 0] > 0).sum() > 20


def _line_samples(lines, step=0.2):
    """Points every ≤ ``step`` mm along the polylines, and the line length each stands for."""
    P = np.asarray(lines.points)
    pts, w = [np.zeros((0, 3))], [np.zeros(0)]
    for c in _line_cells(lines):
        A, B = P[c[:-1]], P[c[1:]]
        k = np.maximum(1, np.ceil(np.linalg.norm(B - A, axis=1) / step).astype(int))
        seg = np.repeat(np.arange(len(A)), k)
        t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k) + 0.5) / k[seg]
        pts.append(A[seg] + t[:, None] * (B - A)[seg])
        w.append(np.linalg.norm(B - A, axis=1)[seg] / k[seg])
    return np.vstack(pts), np.concatenate(w)


def test_typical_spacing_follows_most_vertices():
    from stelaevis._core.meshutil import triangles
    from stelaevis.dor.curvatures import mean_edge_length

    V, F = triangles(syn.plane(20.0, spacing=0.5))
    assert typical_spacing(V, F) == pytest.approx(mean_edge_length(V, F), rel=0.02)
    # a fine grid (0.5 mm, 1681 vertices) joined to a coarse one (4 mm, 36 vertices, larger
    # area): ℓ̄ is pulled up by the coarse triangles, the typical spacing stays with the fine
    fine = syn.plane(20.0, spacing=0.5)
    coarse = syn.plane(20.0, spacing=4.0).translate((20.0, 0.0, 0.0))
    both = fine.merge(coarse, merge_points=False)
    V, F = triangles(both)
    h = typical_spacing(V, F)
    assert h == pytest.approx(0.5 * (2 + np.sqrt(2)) / 3, rel=0.05)
    assert mean_edge_length(V, F) > 1.1 * h


def test_short_chains_must_be_stronger():
    # three straight chains along x, 1 mm segments: 2 mm long at 1.1 T (noise-like), 2 mm long
    # at 2.5 T (a strong short carving), 6 mm long at 1.1 T
    def chain(y, n, s):
        return np.c_[np.arange(n + 1.0), np.full(n + 1, y), np.zeros(n + 1)], np.full(n + 1, s)

    parts = [chain(0.0, 2, 1.1), chain(5.0, 2, 2.5), chain(10.0, 6, 1.1)]
    pts = np.vstack([p for p, _ in parts])
    st = np.concatenate([s for _, s in parts])
    off = np.cumsum([0] + [len(p) for p, _ in parts])
    segs = np.vstack([np.c_[np.arange(o, o + len(p) - 1), np.arange(o + 1, o + len(p))]
                      for o, (p, _) in zip(off, parts)])
    row_chain = np.repeat(np.arange(3), [len(p) - 1 for p, _ in parts])
    kept = set(row_chain[filter_segments(pts, st, segs, low=0.5, high=1.0, min_length=1.0,
                                         short=4.0)])
    assert kept == {1, 2}        # 2 mm < ℓ_s = 4 mm needs (2 − 2/4) T = 1.5 T
    kept = set(row_chain[filter_segments(pts, st, segs, low=0.5, high=1.0, min_length=1.0)])
    assert kept == {0, 1, 2}     # without the rule every chain over T and 1 mm stays


@pytest.mark.slow
def test_stela_defaults_recall_and_precision():
    """Carving borders (mesh edges between carved and uncarved vertices) near a line, and line
    length near a border, both within 1 mm, with the default parameters on the whole open stela.

    Measured 0.67 / 0.89 (the previous defaults, 5 ℓ̄ and chains ≥ 4 r: 0.43 / 0.78). The
    rings' lines lie at the inflection of their 4 mm walls, ~1.8 mm inside the mask border
    (beyond 1 mm), so recall cannot approach 1; the floors leave room for the noise of the
    per-edge placement and fail the previous defaults on both counts."""
    from scipy.spatial import cKDTree

    from stelaevis import samples
    from stelaevis._core.meshutil import triangles, unique_edges

    m = samples.load("stela_open")
    V, F = triangles(m)
    E = unique_edges(F)[0]
    carved = np.asarray(m.point_data[N.CARVED_MASK]) > 0
    b = E[carved[E[:, 0]] != carved[E[:, 1]]]
    border = 0.5 * (V[b[:, 0]] + V[b[:, 1]])
    lines = relief_edges(m)
    S, w = _line_samples(lines)
    recall = np.mean(cKDTree(S).query(border)[0] <= 1.0)
    precision = np.sum(w * (cKDTree(border).query(S)[0] <= 1.0)) / w.sum()
    assert recall > 0.6, recall
    assert precision > 0.85, precision
    # every kind of carving is drawn: V-grooves, faint line and cup pits within 1 mm
    cid = np.asarray(m.point_data["carving_id"])
    kind = np.maximum(cid[b[:, 0]], cid[b[:, 1]])
    near = cKDTree(S).query(border)[0] <= 1.0
    for k, floor in ((2, 0.8), (3, 0.9), (4, 0.5)):
        assert near[kind == k].mean() > floor, (k, near[kind == k].mean())


def test_birdbath_lines_lie_on_the_carved_birds(shared_scan):
    """The real SfM scan (18.8 k vertices, open, 97 components): the default drawing finds the
    two carved birds rather than the hewn outer wall or the scan's open borders.

    The birds rise above the rim (top at z ≈ 75-95 mm in the file's frame): their region is every
    vertex within 12 mm of a vertex above z = 98 mm, 14 % of the area. Measured: 733 mm of lines,
    285 mm on the birds (200 mm front bird, 84 mm right bird), line density on the birds 3.8 × the
    density elsewhere, and 1.35 × the area's share near the open borders. The previous defaults
    gave no line at all."""
    import warnings

    from scipy.spatial import cKDTree

    import stelaevis
    from stelaevis._core.meshutil import boundary_vertices, triangles, vertex_areas

    path = shared_scan("birdbath_carved_birds_nikolov_sfm.vtp")  # fails if missing (see conftest)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = stelaevis.read(path, units="mm")
    V, F = triangles(mesh)
    A = vertex_areas(V, F)
    bird = cKDTree(V[V[:, 2] > 98.0]).query(V)[0] < 12.0
    lines = relief_edges(mesh)
    S, w = _line_samples(lines)
    assert w.sum() > 300.0, w.sum()
    _, nv = cKDTree(V).query(S)
    on = bird[nv]
    density_birds = w[on].sum() / A[bird].sum()
    density_rest = w[~on].sum() / A[~bird].sum()
    assert density_birds > 2.0 * density_rest, (density_birds, density_rest)
    right = V[nv, 0] > 80.0                         # the bird on the +x side of the rim
    assert w[on & right].sum() > 40.0 and w[on & ~right].sum() > 100.0
    # not a drawing of the scan's open borders: no denser within 7 mm of them than its area
    # share allows (the border band holds 26 % of the area)
    bv = boundary_vertices(F, len(V))
    near_b = cKDTree(V[bv]).query(V)[0] < 7.0
    line_b = near_b[nv]
    assert w[line_b].sum() / w.sum() < 2.0 * A[near_b].sum() / A.sum()
    assert density_birds > 2.0 * w[line_b].sum() / A[near_b].sum()
