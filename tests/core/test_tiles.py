"""Tiling with halos (stelaevis.tiles): plans, tile cuts, seams equal to in-core, resume, Dask.

The seam tests run a capability tile by tile and compare every vertex with the in-core result
of the same file: deterministic and counter-based sampled methods must agree within 1e-6
relative (they agree bit for bit for the occlusion family, to ~1e-10 for the curvature
colouring, whose neighbour sums are added in another order). The Dask test kills a worker
process in the middle of a run and counts, in the run's event log, that no finished tile was
computed again.
"""

from __future__ import annotations

import os
import signal
import warnings

import numpy as np
import pytest

import stelaevis
from stelaevis import synthetic
from stelaevis._core.errors import Cancelled, InvalidParameterError
from stelaevis.io.stream import PlyFile
from stelaevis.tiles import (
    HALOS,
    halo,
    load_tile,
    mesh_stats,
    plan_tiles,
    read_events,
    run_tiled,
    write_stela_ply,
)


def _rotation(angle, axis):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.fixture(scope="module")
def stela(tmp_path_factory):
    p = tmp_path_factory.mktemp("tiles") / "stela.ply"
    write_stela_ply(p, nx=110, ny=220, spacing=0.5)
    return p


def _read(p):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return stelaevis.read(p, units="mm")


def _assert_close(a, b, rtol=1e-6, name=""):
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    assert a.shape == b.shape, name
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    with np.errstate(invalid="ignore"):         # inf - inf where both are inf: same
        err = np.abs(a - b) / np.maximum(np.abs(b), 1e-12)
    bad = ~same & ~(err <= rtol)
    assert not bad.any(), f"{name}: {int(bad.sum())} vertices differ, max rel {err[bad].max()}"


def _assert_vo_matches(a, b, border):
    """Tiled VO against in-core: 1e-6 relative off the open borders; within r of an open edge
    (open_border = 1, the unreliable vertices) at most 1 % of them off."""
    inner = np.asarray(border) == 0
    _assert_close(np.asarray(a)[inner], np.asarray(b)[inner], 1e-6, "vo")
    a, b = np.asarray(a, float)[~inner], np.asarray(b, float)[~inner]
    off = ~np.isclose(a, b, rtol=1e-6)
    assert np.count_nonzero(off) <= 0.01 * max(len(a), 1)


def test_stats_match_the_in_core_frame(stela, monkeypatch):
    from stelaevis._core import meshutil

    st = mesh_stats(stela)
    m = _read(stela)
    V = np.asarray(m.points, np.float64)
    F = m.regular_faces
    assert np.array_equal(st.center, V.mean(axis=0))            # bit for bit
    # the unique-edge mean of stelaevis, streamed in buckets and summed as numpy does
    assert st.mean_edge == meshutil.mean_edge_length(V, F)       # bit for bit
    assert st.n_edges == len(meshutil.unique_edges(F)[0])
    # many buckets and many reads of the lengths' file: the same numbers
    from stelaevis.tiles import stats as S

    monkeypatch.setattr(S, "EDGE_ROWS", 5000)
    monkeypatch.setattr(S, "_PAIRWISE_READ", 1000)
    small = mesh_stats(stela, block=7000)
    assert small.mean_edge == st.mean_edge and small.n_edges == st.n_edges
    assert np.array_equal(st.lo, V.min(axis=0)) and np.array_equal(st.hi, V.max(axis=0))
    assert st.extent == max(float(np.abs(V - V.mean(axis=0)).max()), 1.0)
    assert st.hist.sum() == st.n_vertices == m.n_points and st.n_faces == m.n_cells
    assert np.isclose(st.area, m.area, rtol=1e-9)


def test_plan_partitions_the_vertices_and_respects_the_budget(stela):
    from stelaevis.tiles.plan import core_mask

    st = mesh_stats(stela)
    plan = plan_tiles(st, 6.0, budget=9000)
    assert len(plan) > 2
    V = _read(stela).points
    owners = np.zeros(len(V), int)
    for t in plan.tiles:
        owners += core_mask(np.asarray(V, float), t.lo, t.hi)
        assert t.n_load <= 9000
    assert (owners == 1).all()
    with pytest.raises(InvalidParameterError, match="halo"):
        plan_tiles(st, 40.0, budget=2000)


def test_a_tile_holds_the_whole_star_of_its_vertices(stela):
    st = mesh_stats(stela)
    plan = plan_tiles(st, 4.0, n_tiles=4)
    m = _read(stela)
    F = m.regular_faces
    deg = np.bincount(F.ravel(), minlength=m.n_points)
    seen = np.zeros(m.n_points, int)
    for t in plan.tiles:
        tm = load_tile(PlyFile(stela), st, t.lo, t.hi, plan.halo)
        assert np.all(np.diff(tm.gid) > 0) and np.all(np.diff(tm.fid) > 0)  # file order
        assert np.array_equal(tm.gid[tm.F], F[tm.fid])
        # every vertex within the halo of the core has all its faces in the tile
        d = np.bincount(tm.F.ravel(), minlength=len(tm.V))
        inner = tm.exact_edges
        assert np.array_equal(d[inner], deg[tm.gid[inner]])
        seen[tm.gid[tm.core]] += 1
    assert (seen == 1).all()


def test_halos_of_every_capability(stela):
    st = mesh_stats(stela)
    assert set(HALOS) >= {"ambient_occlusion", "curvature_coloring", "extract_relief"}
    h = halo("ambient_occlusion", {"radius": 5.0}, st)       # 4 r: the open-edge skirt
    assert 20.0 < h < 20.0 * 1.05 + 2 * st.max_edge
    hc = halo("curvature_coloring", {}, st)       # default radius 3 ℓ, base 10 r
    r = 3 * st.mean_edge
    assert 1.93 * 10 * r < hc < 2.2 * 10 * r + 10 * st.max_edge
    k = 5                                          # ring passes at 3 edges
    assert halo("curvature_coloring", {"base_scale": 0}, st) == pytest.approx(
        1.02 * (r + (2 * k + 3) * st.max_edge) + 4 * st.max_edge)
    assert halo("extract_relief", {"base_scale": 4.0}, st) > 32.0
    with pytest.raises(InvalidParameterError, match="gi"):
        halo("ambient_occlusion", {"method": "gi"}, st)
    # tileable = declared with tiles= in the registry; parameters are the declared ones
    from stelaevis import registry
    from stelaevis.tiles.capabilities import get, tileable

    assert tileable() == sorted(c.name for c in registry.capabilities() if c.tiles)
    assert set(tileable()) == set(HALOS)
    with pytest.raises(InvalidParameterError, match="cannot be tiled; tiled: ambient"):
        get("curvature")
    with pytest.raises(InvalidParameterError, match="no parameter"):
        halo("ambient_occlusion", {"radius": 5.0, "bogus": 1}, st)
    with pytest.warns(stelaevis.StelaevisDeprecationWarning, match="base_scale"):
        assert halo("curvature_coloring", {"base_radius": 0}, st) == halo(
            "curvature_coloring", {"base_scale": 0}, st)


@pytest.mark.parametrize("case", ["open", "holes", "closed"])
def test_occlusion_seams_equal_in_core(tmp_path, stela, case):
    if case == "open":
        path = stela
    else:
        hf = synthetic.height_field(lambda x, y: 0.8 * np.sin(x / 4) * np.cos(y / 5),
                                    size=(50, 70), spacing=0.5)
        mesh = synthetic.punch_holes(hf, [(-8, 5), (10, -12)], 3.0) if case == "holes" \
            else synthetic.slab(hf, 8.0)
        # a generic pose, as a scan has: on a grid aligned with the kernels' cells, exactly
        # equidistant cells tie in the k-nearest searches, and a k-d tree breaks ties by its
        # shape, which depends on the tile (see docs/scale.md)
        mesh.points = np.asarray(mesh.points) @ _rotation(0.3, (1.0, 2.0, 3.0)).T + 0.37
        # and a scan's noise (1 µm): the slab's back is an exact lattice, whose sites tie in
        # distance; the compiled best-fit planes break such ties by site index, which depends
        # on the extent of the mesh (measured: 0.145 rad at 5 of 35 682 vertices, in-core
        # against the numpy reference as well as against a tile)
        mesh.points = np.asarray(mesh.points) + np.random.default_rng(7).normal(
            scale=1e-3, size=(mesh.n_points, 3))
        path = tmp_path / f"{case}.ply"
        stelaevis.write(mesh, path)
    methods = ["vo", "po", "ao_hemisphere_bfrp", "ao_sphere"] if case == "open" else ["vo"]
    params = {"method": methods, "radius": 4.0, "samples": 8, "azimuths": 4,
              "elevations": 6}
    res = run_tiled(path, "ambient_occlusion", params, tmp_path / "out", tiles=5,
                    scheduler="serial")
    assert res.n_tiles >= 5 and len(res.computed) == res.n_tiles
    ref = stelaevis.ambient_occlusion(_read(path), **params)
    border = np.load(res.arrays["open_border"])
    inner = border == 0
    for name in ("vo", "vo_fraction", "po", "ao_hemisphere_bfrp", "ao_sphere",
                 "open_border", "grey", "RGB"):
        if name in ref.point_data.keys():
            a, b = np.load(res.arrays[name]), np.asarray(ref.point_data[name])
            if name != "open_border" and (~inner).any():
                # vertices within r of an open edge (open_border = 1, the unreliable ones left
                # out of the grey limits): the nadir ray of openness passes exactly through its
                # vertex, and Embree's hit-or-miss there depends on the scene it is built on;
                # VO's chords that cross nothing there are decided by bisection against the
                # surface continued past the edge (docs/occlusion.md), which a tile decides
                # otherwise at a few of them (docs/scale.md, "Known exceptions")
                n_out = np.count_nonzero(~inner)
                diff = ~np.isclose(a[~inner], b[~inner], rtol=1e-6)
                assert np.count_nonzero(diff.reshape(n_out, -1).any(axis=1)) <= 0.01 * n_out
                a, b = a[inner], b[inner]
            _assert_close(a, b, 1e-6, name)
    assert border.any() == (case != "closed")      # no false borders at the tile cuts


def test_curvature_seams_equal_in_core(tmp_path, stela):
    res = run_tiled(stela, "curvature_coloring", {"base_scale": 6.0},
                    tmp_path / "cc.ply", tiles=4, scheduler="serial")
    assert res.params["radius_auto"] and res.n_tiles >= 4
    m = _read(stela)
    ref = stelaevis.curvature_coloring(m, base_scale=6.0)   # auto radius in-core
    assert res.params["radius"] == pytest.approx(3 * res.params["mean_edge"])
    out = _read(tmp_path / "cc.ply")
    for name in ("prominent_curvature", "prominent_dir", "curvature_color"):
        _assert_close(out.point_data[name], ref.point_data[name], 1e-6, name)
    assert res.finish["curvature_lambda"] == pytest.approx(
        float(ref.field_data["curvature_lambda"][0]), rel=1e-9)
    assert np.array_equal(out.point_data["RGB"], ref.point_data["RGB"])
    assert np.array_equal(out.points, m.points)


def test_cancel_then_resume_computes_only_the_rest(tmp_path, stela):
    params = {"method": "vo", "radius": 4.0, "samples": 8}
    seen = []

    def stop_after_two(fraction, message):
        seen.append(message)
        if message.startswith("2 of"):
            return False
        return None

    out = tmp_path / "vo"
    with pytest.raises(Cancelled):
        run_tiled(stela, "ambient_occlusion", params, out, tiles=6, scheduler="serial",
                  progress=stop_after_two)
    work = str(out) + ".tiles"
    first = [t for k, t, _ in read_events(work) if k == "done"]
    assert len(first) == 2
    res = run_tiled(stela, "ambient_occlusion", params, out, tiles=6, scheduler="serial")
    assert sorted(res.reused) == sorted(first)
    assert sorted(res.computed) == sorted(set(range(res.n_tiles)) - set(first))
    done = [t for k, t, _ in read_events(work) if k == "done"]
    assert sorted(done) == list(range(res.n_tiles))           # every tile computed once
    ref = stelaevis.ambient_occlusion(_read(stela), **params)
    _assert_vo_matches(np.load(res.arrays["vo"]), ref.point_data["vo"],
                       ref.point_data["open_border"])
    # a finished run is not redone; other parameters are a new run
    again = run_tiled(stela, "ambient_occlusion", params, out, tiles=6, scheduler="serial")
    assert again.computed == [] and len(read_events(work)) == len(read_events(work))
    with pytest.raises(stelaevis.MeshFileError, match="already exists"):
        run_tiled(stela, "ambient_occlusion", {**params, "seed": 1}, out, tiles=6,
                  scheduler="serial")


@pytest.mark.slow
def test_dask_run_survives_a_killed_worker_without_recomputing(tmp_path):
    # dask is a dev dependency: without it this test fails, it does not skip
    from dask import distributed

    path = tmp_path / "s.ply"
    write_stela_ply(path, nx=160, ny=320, spacing=0.5)
    params = {"method": "vo", "radius": 5.0, "samples": 16}
    env = {"STELAEVIS_THREADS": "1", "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    killed = {}
    work = str(tmp_path / "vo.ply") + ".tiles"
    with distributed.LocalCluster(n_workers=3, threads_per_worker=1, processes=True,
                                  dashboard_address=None, memory_limit="3GB",
                                  env=env) as cluster, distributed.Client(cluster) as client:
        client.run(lambda: __import__("stelaevis.tiles.run"))     # warm imports

        def kill_one(fraction, message):
            # after the first finished tile, kill a worker that is computing another one
            if not killed and message.startswith("1 of"):
                busy = [w for w, tasks in client.processing().items() if tasks]
                pids = client.run(os.getpid)
                victim = busy[0] if busy else next(iter(pids))
                ev = read_events(work)
                killed["done"] = {t for k, t, _ in ev if k == "done"}
                killed["in_flight"] = {t for k, t, pid in ev if k == "start"
                                       and pid == pids[victim]} - killed["done"]
                os.kill(pids[victim], signal.SIGKILL)

        res = run_tiled(path, "ambient_occlusion", params, tmp_path / "vo.ply", tiles=8,
                        scheduler=client, progress=kill_one)
    assert killed, "no worker was killed"
    ev = read_events(res.work_dir)
    done = [t for k, t, _ in ev if k == "done"]
    starts = [t for k, t, _ in ev if k == "start"]
    assert sorted(done) == list(range(res.n_tiles)), "each tile finished exactly once"
    # the tile in flight on the killed worker ran twice, every other tile once; in
    # particular no tile finished before the kill was computed again
    assert len(killed["in_flight"]) == 1, killed
    assert len(starts) == res.n_tiles + 1
    assert all(starts.count(t) == (2 if t in killed["in_flight"] else 1)
               for t in range(res.n_tiles))
    assert killed["done"] and all(starts.count(t) == 1 for t in killed["done"])
    # a tile finished on the killed worker whose answer was lost is rerun by Dask, finds its
    # result on disk and is not computed again (no second start in the log)
    assert sorted(res.computed) == list(range(res.n_tiles)) and not res.reused
    assert len({*res.worker_peak_rss}) >= 2
    ref = stelaevis.ambient_occlusion(_read(path), **params)
    out = _read(tmp_path / "vo.ply")
    _assert_vo_matches(out.point_data["vo"], ref.point_data["vo"], ref.point_data["open_border"])


@pytest.mark.slow
def test_relief_base_levels_are_reconciled(tmp_path, stela):
    """Tiled relief: per-tile extraction, base levels reconciled, one global split. Not
    in-core exact (the height integration is global), but close."""
    res = run_tiled(stela, "extract_relief", {"base_scale": 3.0}, tmp_path / "rel",
                    tiles=3, scheduler="serial")
    assert res.n_tiles >= 3 and res.finish["pairs"] >= 2
    assert res.params["method"] == "mixture"          # hysteresis needs the whole graph
    ref = stelaevis.extract_relief(_read(stela), base_scale=3.0, method="mixture")
    h = np.load(res.arrays["relief_height"])
    d = np.abs(h - np.asarray(ref.point_data["relief_height"]))
    assert np.median(d) < 0.01 and np.percentile(d, 95) < 0.05      # mm; relief ~1.5 mm
    agree = np.mean(np.load(res.arrays["relief_mask"]) == ref.point_data["relief_mask"])
    assert agree > 0.99
    assert res.finish["kind"] == "sunken"


def test_blocked_quantiles_are_numpys():
    from stelaevis.tiles.quantile import blocked_quantiles

    rng = np.random.default_rng(3)
    for trial in range(60):
        n = int(rng.integers(1, 3000))
        a = rng.standard_normal(n) * 10 ** rng.uniform(-3, 3)
        if trial % 3 == 0:
            a = np.round(a, 1)                      # ties
        step = max(n // int(rng.integers(1, 6)), 1)

        def blocks(a=a, step=step):
            return (a[i:i + step] for i in range(0, len(a), step))

        qs = [0.1, 0.9, 0.99, 0.0, 1.0, 0.37]
        assert blocked_quantiles(blocks, qs, bins=int(rng.choice([4, 256]))) == \
            [float(x) for x in np.quantile(a, qs)]
    assert blocked_quantiles(lambda: iter([np.empty(0)]), [0.5]) == [None]


def test_cli_tiles_equal_in_core_and_resume(tmp_path, stela, capsys):
    """``stelaevis ao|curvature --color|relief IN --tiles N`` runs the declared capability tile
    by tile (its options are the declared parameters) and equals the in-core command."""
    from stelaevis.cli import main

    out = tmp_path / "vo.ply"
    argv = ["ao", str(stela), "-o", str(out), "--radius", "4", "--samples", "8", "--tiles", "3",
            "--scheduler", "serial", "--no-progress"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "3 computed, 0 reused" in text and "wrote" in text
    ref = stelaevis.ambient_occlusion(_read(stela), radius=4.0, samples=8)
    m = _read(out)
    _assert_vo_matches(m.point_data["vo"], ref.point_data["vo"], ref.point_data["open_border"])
    _assert_close(m.point_data["open_border"], ref.point_data["open_border"], 0.0, "border")
    inner = np.asarray(ref.point_data["open_border"]) == 0       # grey of the reliable ones
    _assert_close(m.point_data["grey"][inner], ref.point_data["grey"][inner], 0.0, "grey")
    # provenance in the header: parameters, unit, version, the input's SHA-256
    from stelaevis.tiles.stats import sha256_file

    tiled = [c for c in PlyFile(out).comments if c.startswith("stelaevis_tiled")]
    assert len(tiled) == 1 and sha256_file(stela) in tiled[0] and '"unit":"mm"' in tiled[0]
    # a rerun finds the finished run (same input hash and parameters): nothing is computed
    assert main(argv) == 0
    assert "0 computed, 3 reused" in capsys.readouterr().out
    cc = tmp_path / "cc.ply"
    assert main(["curvature", str(stela), "-o", str(cc), "--color", "--base-scale", "6",
                 "--tiles", "2", "--scheduler", "serial", "--no-progress"]) == 0
    ref = stelaevis.curvature_coloring(_read(stela), base_scale=6.0)
    _assert_close(_read(cc).point_data["prominent_curvature"],
                  ref.point_data["prominent_curvature"], 1e-6, "prominent_curvature")
    assert "lambda =" in capsys.readouterr().out
    # what cannot be tiled says so, on one line, before any work
    assert main(["ao", str(stela), "-o", str(tmp_path / "gi.ply"), "--method", "gi",
                 "--tiles", "auto", "--scheduler", "serial"]) == 2
    assert "cannot be tiled" in capsys.readouterr().err
    assert main(["relief", str(stela), "-o", str(tmp_path / "r.ply"), "--tiles", "2",
                 "--table", str(tmp_path / "t.csv"), "--scheduler", "serial"]) == 2
    assert "--table" in capsys.readouterr().err


def test_cli_tiled_vo_by_default_is_the_sampled_vo_and_says_so(tmp_path, stela, capsys):
    """In-core ``--method vo`` defaults to the exact VO, which is not tiled: with ``--tiles`` and
    no ``--samples`` the sampled VO runs with TILED_SAMPLES samples, stderr says so, the header
    records the count, and the values are the in-core sampled VO's with that count."""
    from stelaevis.cli import main
    from stelaevis.tiles.capabilities import TILED_SAMPLES

    out = tmp_path / "vo_default.ply"
    assert main(["ao", str(stela), "-o", str(out), "--radius", "4", "--tiles", "2",
                 "--scheduler", "serial", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"{TILED_SAMPLES} samples" in err and "exact VO runs in-core only" in err
    tiled = [c for c in PlyFile(out).comments if c.startswith("stelaevis_tiled")]
    assert len(tiled) == 1 and f'"samples":{TILED_SAMPLES}' in tiled[0].replace(" ", "")
    ref = stelaevis.ambient_occlusion(_read(stela), radius=4.0, samples=TILED_SAMPLES)
    _assert_vo_matches(_read(out).point_data["vo"], ref.point_data["vo"],
                       ref.point_data["open_border"])


def test_the_frame_hooks_of_the_mesh_context():
    """``MeshContext(center=, mean_edge=)``: a tile's scene, frames and ℓ̄ in the whole mesh's
    frame; the defaults are the in-core ones."""
    from stelaevis._core import meshutil
    from stelaevis._core.context import MeshContext

    mesh = synthetic.height_field(lambda x, y: 0.3 * np.sin(x / 3), size=(20, 20), spacing=0.5)
    # 1 µm of noise: no exact ties between lattice sites (see docs/scale.md, "Ties")
    V = np.asarray(mesh.points, float) + np.random.default_rng(1).normal(
        scale=1e-3, size=(mesh.n_points, 3))
    F = mesh.regular_faces
    plain = MeshContext(V, F)
    assert np.array_equal(plain.ray_scene.center, V.mean(axis=0))
    assert plain.mean_edge_length == meshutil.mean_edge_length(V, F)
    c = V.mean(axis=0) + np.array([100.0, -40.0, 7.0])
    ctx = MeshContext(V, F, center=c, mean_edge=0.25)
    assert np.array_equal(ctx.ray_scene.center, c) and ctx.mean_edge_length == 0.25
    # the frames with the grid origin moved by whole radii are the in-core ones (rounding)
    n0, n1 = plain.frames(2.0)[0], MeshContext(V, F, center=V.mean(axis=0) + 6.0).frames(2.0)[0]
    assert np.abs(n0 - n1).max() < 1e-9
