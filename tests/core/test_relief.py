"""Relief extraction (§B5) against analytic cases and the samples with known relief."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from scipy import sparse
from scipy.spatial import cKDTree

from stelaevis import samples, synthetic
from stelaevis._core import meshutil
from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError
from stelaevis.relief import extraction as relief


def _iou(a, b):
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    return (a & b).sum() / max((a | b).sum(), 1)


def _report(name, out, truth_h):
    h = out.point_data[N.RELIEF_HEIGHT]
    err = h - truth_h
    print(f"{name}: height error RMS {np.sqrt(np.mean(err ** 2)):.3f} mm, "
          f"max {np.abs(err).max():.3f} mm")
    return err


@pytest.fixture(scope="module")
def square():
    return synthetic.raised_square(side=20.0, h=1.0, size=60.0, spacing=0.5)


@pytest.fixture(scope="module")
def square_out(square):
    # the D.o.R. mixture cut (half height), whose §B5 figures these tests check
    return relief.extract_relief(square, base_scale=8.0, method="mixture")


def test_smooth_normals_matches_exact_gaussian(square):
    # grid convolution (splat, separable Gaussian, gather) against the direct Gaussian sum
    V, F = meshutil.triangles(square)
    vec = meshutil.vertex_normals(V, F) * meshutil.vertex_areas(V, F)[:, None]
    sig = 8.0
    S = relief.smooth_normals(V, vec, sig)
    # exact sums at 400 vertices (a few near the square's walls, where the field turns most)
    rng = np.random.default_rng(0)
    q = np.r_[rng.choice(len(V), 300, replace=False),
              np.flatnonzero(np.abs(np.abs(V[:, 0]) - 12) < 0.3)[:100]]
    D = cKDTree(V[q]).sparse_distance_matrix(cKDTree(V), 4 * sig, output_type="coo_matrix")
    Wm = sparse.csr_matrix((np.exp(-D.data ** 2 / (2 * sig ** 2)), (D.row, D.col)),
                           shape=(len(q), len(V)))
    Wm = Wm + sparse.csr_matrix((np.ones(len(q)), (np.arange(len(q)), q)), shape=Wm.shape)
    Se = Wm @ vec
    a, b = relief._normalise(S[q]), relief._normalise(Se)
    ang = np.degrees(np.arccos(np.clip((a * b).sum(1), -1, 1)))
    tilt = np.degrees(np.arccos(np.clip(b[:, 2], -1, 1)))
    # the field itself tilts by up to ~2 degrees; the grid is within 0.2 (mean 0.03) of it
    assert tilt.max() > 1.0
    assert ang.max() < 0.2 and ang.mean() < 0.03


@pytest.mark.parametrize("solver", ["amg", "direct"])
def test_integration_exact_with_exact_base_normals(square, solver):
    # §B5 [MC]: with the true base normals the least-squares heights are exact (pyamg is a
    # dependency of the product: the AMG case fails, not skips, where it is missing)
    V, F = meshutil.triangles(square)
    n = len(V)
    E = relief._edge_list(F, n)
    nB = np.tile([0.0, 0.0, 1.0], (n, 1))
    h, info = relief.integrate_heights(V - V.mean(0), E, nB, meshutil.vertex_areas(V, F),
                                       solver=solver, tol=1e-10)
    err = (h - h.mean()) - (V[:, 2] - V[:, 2].mean())
    assert np.abs(err).max() < 1e-5, info


@pytest.mark.slow
def test_raised_square_b5_numbers(square, square_out):
    # §B5 / §D: 20 x 20 mm square, flat base, two-pass sigma_B = 8 mm -> area ~ 400 mm² (±5 %),
    # plateau ~ 0.92 of 1 mm (we measure 0.96: the pass-2 exclusion is dilated by sigma_B / 4)
    out = square_out
    info = relief.relief_info(out)
    table = relief.relief_table(out)
    assert info["kind"] == "raised" and info["passes"] == 2
    assert len(table) == 1
    assert table[0]["area_mm2"] == pytest.approx(400.0, rel=0.05)
    P = out.points
    centre = (np.abs(P[:, 0]) < 3) & (np.abs(P[:, 1]) < 3)
    plateau = out.point_data[N.RELIEF_HEIGHT][centre].mean()
    assert 0.88 <= plateau <= 1.02
    mask = out.point_data[N.RELIEF_MASK]
    assert mask.dtype == np.uint8
    assert _iou(mask, square.point_data[N.RELIEF_MASK_TRUE]) > 0.95
    # volume = integral of the height over the region ~ plateau x 400 mm²
    assert table[0]["volume_mm3"] == pytest.approx(400.0 * plateau, rel=0.1)
    assert table[0]["max_mm"] == pytest.approx(plateau, abs=0.05)
    assert -11 < table[0]["xmin"] <= -10 and 10 <= table[0]["xmax"] < 11
    region = out.point_data[N.RELIEF_REGION]
    assert region.dtype == np.int32 and set(np.unique(region)) == {-1, 0}
    _report("raised square", out, square.point_data[N.TRUE_HEIGHT])


@pytest.mark.slow
def test_single_pass_underestimates_the_plateau(square, square_out):
    one = relief.extract_relief(square, base_scale=8.0, two_pass=False, adaptive=False,
                                method="mixture")
    P = square.points
    centre = (np.abs(P[:, 0]) < 3) & (np.abs(P[:, 1]) < 3)
    h1 = one.point_data[N.RELIEF_HEIGHT][centre].mean()
    h2 = square_out.point_data[N.RELIEF_HEIGHT][centre].mean()
    # plain Gaussian smoothing flattens the relief (§B5: 0.50 at 8 mm; exact 3-D Gaussian 0.40)
    assert 0.3 < h1 < 0.6 and h2 > h1 + 0.3


@pytest.mark.slow
def test_noisy_plane_has_no_relief():
    m = synthetic.plane(size=60.0, spacing=0.5, noise=0.03, seed=1)
    out = relief.extract_relief(m, base_scale=8.0)
    area = meshutil.vertex_areas(*meshutil.triangles(m)).sum()
    info = relief.relief_info(out)
    assert info["relief_area_mm2"] < 0.002 * area
    assert np.abs(out.point_data[N.RELIEF_HEIGHT]).max() < 0.3


@pytest.mark.slow
def test_incised_groove_is_sunken():
    m = synthetic.v_groove(w=4.0, d=1.0, length=40.0, size=60.0, spacing=0.5, noise=0.02)
    out = relief.extract_relief(m, base_scale=4.0)
    info = relief.relief_info(out)
    assert info["kind"] == "sunken"
    h = out.point_data[N.RELIEF_HEIGHT]
    assert h.min() == pytest.approx(-1.0, abs=0.25)
    assert relief.relief_table(out)[0]["max_mm"] > 0.7   # depth, positive


@pytest.mark.slow
def test_open_mesh_with_holes_and_noise():
    m = synthetic.raised_square(size=60.0, spacing=0.5, noise=0.02, seed=2)
    m = synthetic.punch_holes(m, [(18.0, 0.0, 0.0), (-15.0, -15.0, 0.0)], 3.0)
    out = relief.extract_relief(m, base_scale=8.0, method="mixture")
    assert _iou(out.point_data[N.RELIEF_MASK], m.point_data[N.RELIEF_MASK_TRUE]) > 0.93
    assert relief.relief_table(out)[0]["area_mm2"] == pytest.approx(400.0, rel=0.06)


@pytest.mark.slow
def test_gmm_threshold_is_the_analytic_crossing():
    rng = np.random.default_rng(0)
    h = np.r_[rng.normal(0.0, 1.0, 160_000), rng.normal(4.0, 1.0, 40_000)]
    gm = relief.gmm_threshold(h, np.ones(len(h)))
    # 0.8 N(t; 0, 1) = 0.2 N(t; 4, 1)  ->  t = 2 + ln(4) / 4; sampling error ~0.01
    assert gm["tau"] == pytest.approx(2.0 + np.log(4.0) / 4.0, abs=0.05)
    assert gm["weights"][0] == pytest.approx(0.8, abs=0.01)
    gf = relief.gmm_threshold(h, np.ones(len(h)), covariance="full")
    assert gf["tau"] == pytest.approx(2.0 + np.log(4.0) / 4.0, abs=0.08)


def test_gmm_threshold_on_a_single_level_splits_nothing_quietly():
    # a clean, modelled face of a closed block: every height 0 (found on stela_wide's sides)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")      # no k-means or divide-by-zero warning
        gm = relief.gmm_threshold(np.zeros(1200), np.ones(1200))
        assert gm["tau"] is None and gm["separation"] == 0.0 and gm["samples"] == 1200
        rng = np.random.default_rng(1)
        h = np.r_[rng.normal(0.0, 0.1, 4000), rng.normal(-2.0, 0.1, 1000)]
        flat = np.zeros(1300)
        patches = [np.arange(5000), np.arange(5000, 6300)]
        from stelaevis.relief.threshold import mixture_split

        gm2, mask, kind = mixture_split(np.r_[h, flat], np.ones(6300), patches,
                                        "auto")
    assert kind == "sunken" and not mask[5000:].any()
    # the carved patch's split: the crossing of 0.8 N(0, 0.1) and 0.2 N(-2, 0.1), about -1
    assert mask[4000:5000].mean() > 0.99 and mask[:4000].mean() < 0.01


@pytest.mark.slow
def test_relief_object_iou_and_height_error():
    m = samples.load("relief")
    # truth = the half-height contour: the D.o.R. mixture's tied cut
    out = relief.extract_relief(m, base_scale=6.0, method="mixture")
    iou = _iou(out.point_data[N.RELIEF_MASK], m.point_data[N.RELIEF_MASK_TRUE])
    err = _report(f"relief object (IoU {iou:.3f})", out, m.point_data[N.TRUE_HEIGHT])
    assert iou >= 0.85
    assert relief.relief_info(out)["kind"] == "raised"
    assert np.sqrt(np.mean(err ** 2)) < 0.1


@pytest.mark.slow
def test_stela_open_engravings_iou_and_depth_error():
    # carvings of 0.6-4 mm on a surface with 0.35 mm roughness: covariance="auto" takes the
    # heteroscedastic mixture (relief spread > 0.7 of its depth), which cuts where the base's
    # scatter ends; pits of 7-28 mm² are kept
    m = samples.load("stela_open")
    out = relief.extract_relief(m, base_scale=6.0, min_area=2.0, method="mixture")
    iou = _iou(out.point_data[N.RELIEF_MASK], m.point_data[N.CARVED_MASK])
    err = _report(f"stela open (IoU {iou:.3f})", out, -m.point_data[N.TRUE_DEPTH])
    info = relief.relief_info(out)
    assert info["kind"] == "sunken" and info["covariance"] == "full"
    assert iou >= 0.75
    assert np.sqrt(np.mean(err ** 2)) < 0.25


@pytest.mark.slow
def test_stela_closed_block_iou_over_all_vertices():
    # the same carved front on a watertight block with 90 degree edges: the front, four sides
    # and back are split at the creases (smoothed, integrated and thresholded apart), so the
    # edges give neither level steps nor false relief. IoU over ALL vertices.
    m = samples.load("stela_closed")
    out = relief.extract_relief(m, base_scale=6.0, min_area=2.0, method="mixture")
    mask = out.point_data[N.RELIEF_MASK].astype(bool)
    iou = _iou(mask, m.point_data[N.CARVED_MASK])
    err = _report(f"stela closed (IoU {iou:.3f})", out, -m.point_data[N.TRUE_DEPTH])
    info = relief.relief_info(out)
    assert info["kind"] == "sunken" and info["patches"] == 6
    assert iou >= 0.75
    front = m.point_data["front_face"].astype(bool)
    assert not mask[~front].any()                        # no relief on the sides or back
    h = out.point_data[N.RELIEF_HEIGHT]
    assert np.abs(h[~front]).max() < 0.5                 # no level steps (noise 0.05 mm)
    assert np.sqrt(np.mean(err[front] ** 2)) < 0.25


def test_crease_buckets_block_and_smooth_cylinder():
    def crease(m):
        V, F = meshutil.triangles(m)
        V = V - V.mean(0)
        E = relief._edge_list(F, len(V))
        return relief.crease_buckets(V, E, meshutil.vertex_normals(V, F),
                                     meshutil.vertex_areas(V, F), 6.0)

    # box: six faces, no two of them mix
    b, allow = crease(synthetic.box(size=(60.0, 40.0, 30.0), spacing=1.0))
    assert allow is not None and np.array_equal(allow, np.eye(6, dtype=bool))
    assert len(np.unique(b)) == 6
    # open tube R = 40: its side turns through four buckets smoothly -> no crease at all
    assert crease(synthetic.cylinder(R=40.0, height=40.0, spacing=1.0, capped=False))[1] is None
    # capped: caps cut from the side, the side's four buckets still mix
    _, allow = crease(synthetic.cylinder(R=40.0, height=40.0, spacing=1.0, capped=True))
    assert allow is not None and allow[0, 2] and allow[1, 3] and not allow[0, 4]
    assert not allow[2, 5] and not allow[4, 5]


def test_crease_buckets_face_tilted_towards_a_sharp_edge():
    # a 80 x 60 x 30 mm box bent about y over its -x half (radius R, neutral plane z = 0): the
    # top face is an arc that tilts 31 degrees down at x = -40 mm, and the -x side stays
    # perpendicular to it there (a 90 degree dihedral, analytic). At sigma = 6 mm the top's
    # edge band leans over to the side's -x bucket; measured between "band + side" and the
    # top's interior the crease reads 45-60 degrees and a 60 degree crease angle missed it.
    # Moving the band to the face whose one-bucket normal matches its own normals before the
    # buckets are compared measures the edge itself (about 90 degrees).
    a, h, w, tilt = 40.0, 30.0, 60.0, np.radians(31.0)
    m = synthetic.box(size=(2 * a, w, h), spacing=1.0)
    V0, F = meshutil.triangles(m)
    V0 = V0 - V0.mean(0)
    x, y, z = V0.T
    R = a / tilt
    ph, r = np.minimum(x, 0.0) / R, R + z
    V = np.where((x < 0)[:, None], np.c_[r * np.sin(ph), y, r * np.cos(ph) - R], V0)
    E = relief._edge_list(F, len(V))
    b, allow = relief.crease_buckets(V, E, meshutil.vertex_normals(V, F),
                                     meshutil.vertex_areas(V, F), 6.0, angle=60.0)
    assert allow is not None and not allow[0, 5]          # top / -x side: a crease
    inner = np.abs(y) < w / 2 - 0.5                        # off the +-y rims
    top = (z > h / 2 - 1e-6) & inner & (x > -a + 0.5)      # the top, edge row excluded
    side = (x < -a + 1e-6) & inner & (z < h / 2 - 0.5)     # the -x side below it
    assert top.sum() > 4000 and side.sum() > 1500
    assert np.all(b[top] == 5)        # the band (tilted 31 degrees) stays with the top
    assert np.all(b[side] == 0)
    # and the crease edges run along the true edge: every crease edge touches the edge row
    # or the side (none inside the top)
    crease = ~allow[b[E[:, 0]], b[E[:, 1]]]
    on_top = top[E[:, 0]] & top[E[:, 1]]
    assert crease.any() and not (crease & on_top).any()


@pytest.mark.slow
def test_crease_buckets_rock_panel_closed_edges():
    # the closed rock panel (generated; front vertices known): at the provisional 8 mm its
    # dome's band along x = -150 mm (tilted 31 degrees against a perpendicular side) took the
    # side's bucket and the crease there measured 29.7 degrees, under the 30 degree angle
    from stelaevis import family

    m = family.build("rock_panel", "closed")
    V, F = meshutil.triangles(m)
    V = V - V.mean(0)
    E = relief._edge_list(F, len(V))
    front = np.asarray(m.point_data["front_index"]) >= 0
    b, allow = relief.crease_buckets(V, E, meshutil.vertex_normals(V, F),
                                     meshutil.vertex_areas(V, F), 8.0)
    assert allow is not None
    assert not allow[0, 5] and not allow[1, 5] and not allow[2, 5] and not allow[3, 5]
    assert not (b[~front] == 5).any()
    # the face keeps its band: only vertices on or next to its outline (the outline is about
    # 800 vertices; 1,953 left the face's bucket before) are in a side's bucket
    assert (b[front] != 5).sum() < 800


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["box", "capped cylinder"])
def test_closed_solids_without_relief(shape):
    # sharp edges are base geometry: no relief, heights at the noise level everywhere
    if shape == "box":
        m = synthetic.box(size=(60.0, 40.0, 30.0), spacing=1.0, noise=0.02)
    else:
        m = synthetic.cylinder(R=40.0, height=40.0, spacing=1.0, noise=0.02)
    out = relief.extract_relief(m, base_scale=6.0)
    assert relief.relief_info(out)["relief_area_mm2"] == 0.0
    assert np.abs(out.point_data[N.RELIEF_HEIGHT]).max() < 0.15   # 0.02 mm noise, max ~0.08
    # without the crease test the edges read as relief or as level steps
    plain = relief.extract_relief(m, base_scale=6.0, crease_angle=None)
    assert np.abs(plain.point_data[N.RELIEF_HEIGHT]).max() > 0.5


@pytest.mark.slow
def test_covariance_auto_keeps_tied_on_a_plateau(square_out):
    # one relief level (plateau + walls): spread <= 1/sqrt(3) of the height -> tied mixture
    assert relief.relief_info(square_out)["covariance"] == "tied"


@pytest.mark.slow
def test_table_csv_and_json(square_out, tmp_path):
    p_csv = relief.write_relief_table(square_out, tmp_path / "regions.csv")
    with open(p_csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1 and float(rows[0]["area_mm2"]) == pytest.approx(400, rel=0.05)
    assert set(relief.TABLE_COLUMNS) == set(rows[0])
    p_json = relief.write_relief_table(square_out, tmp_path / "regions.json")
    doc = json.loads(open(p_json).read())
    assert doc["unit"] == "mm" and doc["regions"][0]["kind"] == "raised"
    assert doc["provenance"]["history"][-1]["operation"] == "extract_relief"
    with pytest.raises(InvalidParameterError, match="csv"):
        relief.write_relief_table(square_out, tmp_path / "regions.txt")


@pytest.mark.slow
def test_validation_and_accessor(square):
    with pytest.raises(InvalidParameterError, match="mode"):
        relief.extract_relief(square, mode="up")
    with pytest.raises(InvalidParameterError, match="base_scale"):
        relief.extract_relief(square, base_scale=-1.0)
    with pytest.raises(InvalidParameterError, match="crease_angle"):
        relief.extract_relief(square, crease_angle=200.0)
    with pytest.raises(InvalidParameterError, match="covariance"):
        relief.extract_relief(square, covariance="diag")
    with pytest.raises(InvalidParameterError, match="edge length"):
        relief.extract_relief(square, base_scale=0.3)
    with pytest.raises(InvalidParameterError, match="extract_relief"):
        relief.relief_table(square)
    small = synthetic.raised_square(side=10.0, size=30.0, spacing=0.5)
    out = small.stelaevis.extract_relief(base_scale=4.0, mode="raised")
    assert out.point_data[N.RELIEF_MASK].any() and N.RELIEF_MASK not in small.point_data


@pytest.mark.slow
def test_cancel_through_progress(square):
    from stelaevis._core.errors import Cancelled

    with pytest.raises(Cancelled):
        relief.extract_relief(square, base_scale=8.0, progress=lambda f, m: f < 0.3)


@pytest.mark.slow
@pytest.mark.parametrize("side,size,scale", [(6.0, 30.0, 3.0), (10.0, 30.0, 4.0)])
def test_auto_mixture_keeps_small_plateaus_at_mid_height(side, size, scale):
    # one relief level: "auto" must keep the tied cut (the full one takes in the walls' foot)
    sq = synthetic.raised_square(side=side, size=size, spacing=0.5)
    out = relief.extract_relief(sq, base_scale=scale, method="mixture")
    assert relief.relief_info(out)["covariance"] == "tied"
    area = relief.relief_table(out)[0]["area_mm2"]
    assert area == pytest.approx(side * side, rel=0.15)


@pytest.mark.slow
def test_cancel_reaches_the_solver_iterations(square):
    """The callback is consulted inside the long phases too (each base-normal smoothing, each
    iteration of the height solver), so a cancel does not wait for a whole phase: stopping at
    the first check after the pass-1 solve has started raises Cancelled."""
    from stelaevis._core.errors import Cancelled

    seen = []
    relief.extract_relief(square, progress=lambda f, msg="": seen.append(f))
    steps = len(set(seen))
    assert len(seen) > steps + 3          # checks between the progress steps (solver, smoothing)
    at_solve = [i for i, f in enumerate(seen) if f == pytest.approx(0.2)]
    assert len(at_solve) > 2              # the pass-1 solve reports each iteration
    k = at_solve[1]
    calls = []

    def stop(f, msg=""):
        calls.append(f)
        return len(calls) <= k

    with pytest.raises(Cancelled):
        relief.extract_relief(square, progress=stop)
    assert len(calls) == k + 1 and calls[-1] == pytest.approx(0.2)


def test_birdbath_defaults_give_the_two_birds_raised(shared_scan):
    """The real SfM bird bath (18.8 k vertices, open, 97 components, creases at its rims): with
    the defaults the two carved birds are the two largest raised regions and nothing else is
    large (issue 14). The birds rise above the rim (z > 98 mm in the file's frame; their zone:
    within 12 mm of such a vertex). Measured: scale 32 mm, regions of 7,434 and 5,417 mm², the
    next 67 mm²; an open mesh's largest part between creases (the bowl) carries no relief
    here, so the closed-block fallback rule must not apply to it (it gave 16 mm and 5,879 /
    3,624 mm²), nor the closed blocks' crease claim: across the rim's crease it took in the
    wings' feather grooves (8,578 and 6,143 mm², the grooves gone from the tracing), so the
    birds stay under 8,000 and 5,800 mm² (halfway)."""
    import warnings

    import stelaevis
    from stelaevis.relief import relief_info, relief_table

    path = shared_scan("birdbath_carved_birds_nikolov_sfm.vtp")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = stelaevis.read(path, units="mm")
        out = relief.extract_relief(mesh)
    info = relief_info(out)
    assert info["kind"] == "raised"
    table = sorted(relief_table(out), key=lambda r: -r["area_mm2"])
    assert len(table) >= 2
    a1, a2 = table[0]["area_mm2"], table[1]["area_mm2"]
    assert a1 > 4000.0 and a2 > 4000.0, (a1, a2)
    assert a1 < 8000.0 and a2 < 5800.0, (a1, a2)      # the feather grooves stay out
    assert all(r["area_mm2"] < 0.1 * a2 for r in table[2:]), [r["area_mm2"] for r in table[:4]]
    V = np.asarray(out.points)
    bird = cKDTree(V[V[:, 2] > 98.0]).query(V)[0] < 12.0
    region = np.asarray(out.point_data[N.RELIEF_REGION])
    for row in table[:2]:
        on = region == row["region"]
        assert bird[on].mean() > 0.6, (row["region"], bird[on].mean())


def test_region_areas_of_regions_without_a_whole_face():
    # two one-vertex regions on a grid: no face lies wholly inside either (the whole-face sum is
    # empty, which numpy counts in integers), so each region's area is a third of each face
    # around it (no threshold given): its barycentric vertex area
    from stelaevis.relief.table import region_areas

    m = synthetic.plane(size=4.0, spacing=1.0)
    V, F = meshutil.triangles(m)
    inner = np.flatnonzero((np.abs(V[:, 0]) < 1.5) & (np.abs(V[:, 1]) < 1.5))
    region = np.full(len(V), -1)
    region[inner[0]], region[inner[-1]] = 0, 1
    A = region_areas(V, F, np.zeros(len(V)), region, None, "raised", 2)
    assert A.dtype.kind == "f"
    np.testing.assert_allclose(A, meshutil.vertex_areas(V, F)[[inner[0], inner[-1]]], rtol=1e-9)
