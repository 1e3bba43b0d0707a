"""The noise-seeded cut degrades gracefully: a ladder of seed levels (issue 14, rock_panel).

When the mixture does not separate, the hysteresis is seeded from the base's noise: regions
beyond ``SEED_K`` robust scatters covering ``min_area``. If none does, the level descends by
``SEED_STEP`` while one side alone covers ``min_area``, down to ``SEED_FLOOR`` (or the Gaussian
level whose tail area is ``min_area``). Ground truth from :mod:`stelaevis.family`.
"""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import sparse

from stelaevis import family, relief
from stelaevis._core import names as N
from stelaevis.relief import extraction as ex


def _grid(n):
    """The 4-neighbour graph of an n x n grid, unit vertex areas (mm^2)."""
    idx = np.arange(n * n).reshape(n, n)
    i = np.concatenate([idx[:, :-1].ravel(), idx[:-1, :].ravel()])
    j = np.concatenate([idx[:, 1:].ravel(), idx[1:, :].ravel()])
    W = sparse.coo_matrix((np.ones(len(i)), (i, j)), shape=(n * n, n * n))
    return SimpleNamespace(W=(W + W.T).tocsr(), areas=np.ones(n * n))


def _opts(min_area, ladder=True):
    return SimpleNamespace(min_area=min_area, mode="auto", seed_ladder=ladder)


def _with_noise(mesh, sd, seed):
    """``mesh`` with N(0, sd) mm added along its vertex normals."""
    nrm = np.asarray(mesh.compute_normals(point_normals=True, cell_normals=False,
                                          split_vertices=False, auto_orient_normals=False,
                                          consistent_normals=False).point_data["Normals"])
    out = mesh.copy()
    rng = np.random.default_rng(seed)
    out.points = np.asarray(mesh.points) + rng.normal(0.0, sd, len(nrm))[:, None] * nrm
    return out


def _extract(mesh):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return relief.extract_relief(mesh)


def test_noise_seed_ladder_analytic():
    """A 100 x 100 grid of unit-SD heights (robust scatter ~1). A pit of 5 x 5 vertices at
    -5.7 (25 mm^2 over min_area 20) is not a seed at 6 scatters, is at 5.5; with a bump of the
    same size at +5.7 on the other side the level is within the roughness: no seed. Pure noise
    gives none (its largest region beyond the floor, 4.5 scatters, is a vertex or two)."""
    n = 100
    s = _grid(n)
    rng = np.random.default_rng(3)
    h = np.clip(rng.normal(0.0, 1.0, n * n), -4.0, 4.0).reshape(n, n)
    seeds, kind, rec = ex._noise_seeds(s, _opts(20.0), h.ravel())
    assert seeds is None and rec["level_k"] is None
    assert rec["floor_k"] == pytest.approx(max(ex.SEED_FLOOR, 3.54), abs=0.01)  # isf(20/1e4)
    pit = h.copy()
    pit[40:45, 40:45] = -5.7
    seeds, kind, rec = ex._noise_seeds(s, _opts(20.0), pit.ravel())
    assert kind == "sunken" and rec["level_k"] == pytest.approx(5.5)
    expect = np.zeros((n, n), dtype=bool)
    expect[40:45, 40:45] = True
    np.testing.assert_array_equal(seeds, expect.ravel())
    assert rec["seed_area_mm2"] == pytest.approx(25.0)
    # without the ladder (a first pipeline that a retry may follow) the strict level only
    seeds, _, rec = ex._noise_seeds(s, _opts(20.0, ladder=False), pit.ravel())
    assert seeds is None and rec["level_k"] is None and not rec["ladder"]
    both = pit.copy()
    both[70:75, 70:75] = 5.7
    seeds, _, rec = ex._noise_seeds(s, _opts(20.0), both.ravel())
    assert seeds is None and rec["level_k"] is None
    # a pit beyond SEED_K is taken at SEED_K whatever the other side holds (as before)
    deep = both.copy()
    deep[40:45, 40:45] = -6.5
    seeds, kind, rec = ex._noise_seeds(s, _opts(20.0), deep.ravel())
    assert kind == "sunken" and rec["level_k"] == pytest.approx(ex.SEED_K)


@pytest.mark.slow
def test_open_rock_panel_with_added_noise_keeps_its_relief():
    """0.02 mm of noise added along the normals (numpy seed 2) shrank the one seed patch at
    6 scatters under min_area: no relief at all (IoU 0.000). The ladder seeds at 5.5 scatters:
    IoU against the truth 0.774 (0.777 unperturbed), against the unperturbed cut 0.987."""
    mesh = family.build("rock_panel", "open")
    t = np.asarray(mesh.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    out = _extract(_with_noise(mesh, 0.02, 2))
    p = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
    iou = (t & p).sum() / (t | p).sum()
    assert iou >= 0.7, iou
    hy = relief.relief_info(out)["hysteresis"]
    assert hy["seeded_by"] == "noise"
    assert hy["noise_seeds"]["level_k"] < ex.SEED_K
    assert hy["noise_seeds"]["level_k"] >= hy["noise_seeds"]["floor_k"]


@pytest.mark.slow
@pytest.mark.parametrize("name,variant", [("rock_panel", "open"), ("rock_panel", "holes"),
                                          ("stela_wide", "open"), ("stela_wavy", "holes")])
def test_uncarved_rough_surface_gives_no_relief(name, variant):
    """The same rough surfaces (same roughness, same scan noise) with the carvings left out:
    the ladder must not reach into the roughness (no relief vertex at all)."""
    mesh = family.build(name, variant, carved=False)
    assert not np.asarray(mesh.point_data[N.TRUE_HEIGHT]).any()
    out = _extract(mesh)
    assert not np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool).any()


@pytest.mark.parametrize("name,variant", [("rock_panel", "holes"), ("deer_stone", "open"),
                                          ("coin", "open")])
def test_uncarved_member_is_the_same_surface(name, variant):
    """``carved=False``: zero truth, and the same vertices wherever the carved member has none
    (the same roughness and noise drawn), so it is the carved member's own null."""
    a = family.build(name, variant)
    b = family.build(name, variant, carved=False)
    assert a.n_points == b.n_points
    assert not np.asarray(b.point_data[N.TRUE_HEIGHT]).any()
    assert not np.asarray(b.point_data[N.RELIEF_MASK_TRUE]).any()
    flat = np.asarray(a.point_data[N.TRUE_HEIGHT]) == 0.0
    assert flat.mean() > 0.5
    np.testing.assert_allclose(np.asarray(a.points)[flat], np.asarray(b.points)[flat],
                               atol=1e-9)
