"""The renames of issue 13: every old spelling still works for one release, with a
:class:`StelaevisDeprecationWarning`, on every face (function, accessor, CLI, VTK filter, batch
step, GUI operation), and gives the same result as the new spelling."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import pyvista as pv

from stelaevis import registry
from stelaevis import synthetic as syn
from stelaevis._core import names as N
from stelaevis._core.deprecation import StelaevisDeprecationWarning
from stelaevis._core.errors import InvalidParameterError

DEP = StelaevisDeprecationWarning


@pytest.fixture(scope="module")
def step():
    return syn.smoothed_step(h=1.0, s=1.0, size=12.0, spacing=0.25)


@pytest.fixture
def no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DEP)
        yield


def test_every_declared_rename_is_accepted_by_its_function():
    for cap in registry.capabilities():
        fn = registry.resolve(cap)
        assert getattr(fn, "__stelaevis_renamed__", {}) == cap.renamed, cap.name
        for new in cap.renamed.values():
            cap.param(new)


# --- base_radius -> base_scale ---------------------------------------------------------------
def test_base_radius_keyword(step, no_warning):
    from stelaevis.dor.curvatures import curvature_coloring
    from stelaevis.dor.edges import relief_edges

    new = curvature_coloring(step, base_scale=40.0)
    with pytest.warns(DEP, match=r"base_radius=.*0\.2.*base_scale="):
        old = curvature_coloring(step, base_radius=40.0)
    assert np.array_equal(new[N.CURVATURE_COLOR], old[N.CURVATURE_COLOR])
    with pytest.warns(DEP, match="base_scale"):
        acc = step.stelaevis.curvature_coloring(base_radius=40.0)
    assert np.array_equal(new[N.CURVATURE_COLOR], acc[N.CURVATURE_COLOR])
    with pytest.raises(InvalidParameterError, match="base_scale= only"):
        curvature_coloring(step, base_scale=40.0, base_radius=40.0)
    lines = relief_edges(step, base_scale=40.0)
    with pytest.warns(DEP, match="base_scale"):
        old = relief_edges(step, base_radius=40.0)
    assert np.array_equal(lines.points, old.points)


def test_base_radius_cli(tmp_path, capsys, step):
    from stelaevis.cli import build_parser, main

    src = tmp_path / "step.vtp"
    pv.PolyData(step.points, faces=step.faces).save(src)
    new, old = tmp_path / "new.vtp", tmp_path / "old.vtp"
    assert main(["curvature", str(src), "-o", str(new), "--units", "mm", "--color",
                 "--base-scale", "40", "--no-progress"]) == 0
    with pytest.warns(DEP, match="--base-radius is deprecated.*--base-scale"):
        assert main(["curvature", str(src), "-o", str(old), "--units", "mm", "--color",
                     "--base-radius", "40", "--no-progress"]) == 0
    assert np.array_equal(pv.read(new)[N.CURVATURE_COLOR], pv.read(old)[N.CURVATURE_COLOR])
    assert main(["edges", str(src), "-o", str(tmp_path / "e.vtp"), "--units", "mm",
                 "--base-scale", "40", "--base-radius", "30", "--no-progress"]) == 2
    assert "give --base-scale only" in capsys.readouterr().err
    helps = build_parser()._subparsers._group_actions[0].choices
    for cmd in ("curvature", "edges"):
        text = helps[cmd].format_help()
        assert "--base-scale" in text and "--base-radius" not in text


def test_base_radius_filter(step):
    from stelaevis.filters import CurvatureColoringFilter, ReliefEdgesFilter

    for cls in (CurvatureColoringFilter, ReliefEdgesFilter):
        f = cls()
        with pytest.warns(DEP, match=r"SetBaseRadius is deprecated.*SetBaseScale"):
            f.SetBaseRadius(40.0)
        assert f.GetBaseScale() == 40.0
        with pytest.warns(DEP, match="GetBaseScale"):
            assert f.GetBaseRadius() == 40.0
        assert f.parameters()["base_scale"] == 40.0


def test_base_radius_batch_step_and_gui_value(no_warning):
    from stelaevis.batch import load_pipeline

    assert load_pipeline([{"op": "relief_edges", "base_radius": 40.0}])
    op = registry.operation("curvature_coloring")
    with pytest.warns(DEP, match="'base_radius' is called 'base_scale'"):
        args = op.arguments({"base_radius": 40.0})
    assert args["base_scale"] == 40.0 and "base_radius" not in args


# --- section_from_line(view_dir=) -> view_direction -------------------------------------------
def test_view_dir_keyword(no_warning):
    from stelaevis.measure.section import section_from_line

    groove = syn.gaussian_groove(depth=1.0, sigma=2.0, size=30.0, spacing=0.5)
    pos = section_from_line(groove, (-10, 0, 0), (10, 0, 0), (0, 0, -1))
    kw = section_from_line(groove, (-10, 0, 0), (10, 0, 0), view_direction=(0, 0, -1))
    with pytest.warns(DEP, match=r"view_dir=.*view_direction="):
        old = section_from_line(groove, (-10, 0, 0), (10, 0, 0), view_dir=(0, 0, -1))
    for sec in (kw, old):
        assert all(np.array_equal(a, b) for a, b in zip(pos.polylines, sec.polylines))
    assert pos.parameters["view_direction"] == [0.0, 0.0, -1.0]
    assert np.array_equal(pos.view_direction, (0, 0, -1))
    with pytest.warns(DEP, match="Section.view_direction"):
        assert np.array_equal(pos.view_dir, pos.view_direction)


# --- ambient_occlusion: normal= -> frame=; vo is the exact VO unless samples are given -----
@pytest.fixture(scope="module")
def dimple():
    return syn.dimple(R=5.0, size=20.0, spacing=0.5)


def test_normal_keyword(dimple, no_warning):
    from stelaevis.occlusion import ambient_occlusion

    new = ambient_occlusion(dimple, method=["vo", "svf"], radius=2.5, frame="vertex",
                            elevations=6)
    with pytest.warns(DEP, match=r"normal=.*frame="):
        old = ambient_occlusion(dimple, method=["vo", "svf"], radius=2.5, normal="vertex",
                                elevations=6)
    for name in (N.VO, N.SVF, N.GREY):
        assert np.array_equal(new[name], old[name]), name
    default = ambient_occlusion(dimple, method="svf", radius=2.5, elevations=6)
    assert not np.array_equal(new[N.SVF], default[N.SVF])     # the frame is used
    from stelaevis._core.provenance import history

    assert history(new)[-1]["parameters"]["frame"] == "vertex"
    with pytest.raises(InvalidParameterError, match="frame must be"):
        ambient_occlusion(dimple, method="svf", radius=2.5, frame="normal")


def test_vo_is_exact_by_default_and_sampled_with_samples(dimple, no_warning):
    from stelaevis._core.provenance import history
    from stelaevis.occlusion import ambient_occlusion

    exact = ambient_occlusion(dimple, method="vo_exact", radius=2.5)
    default = ambient_occlusion(dimple, method="vo", radius=2.5)      # no warning (0.2)
    none = ambient_occlusion(dimple, method="vo", radius=2.5, samples=None)
    for name in (N.VO, N.VO_FRACTION, N.OPEN_BORDER, N.GREY, N.RGB):
        assert np.array_equal(default[name], exact[name]), name
        assert np.array_equal(none[name], exact[name]), name
    assert set(default.point_data.keys()) == set(exact.point_data.keys())
    p_def, p_ex = history(default)[-1]["parameters"], history(exact)[-1]["parameters"]
    assert p_def["method"] == "vo" and p_ex["method"] == "vo_exact"
    assert p_def["vo_algorithm"] == p_ex["vo_algorithm"] == "exact"
    assert p_def["samples"] is p_ex["samples"] is None
    # samples given: the sampled VO of Part II, recorded so
    sampled = ambient_occlusion(dimple, method="vo", radius=2.5, samples=16)
    p_s = history(sampled)[-1]["parameters"]
    assert p_s["vo_algorithm"] == "sampled" and p_s["samples"] == 16
    assert not np.array_equal(sampled[N.VO], exact[N.VO])
    # vo_exact takes no samples: any value is ignored, without a warning
    again = ambient_occlusion(dimple, method="vo_exact", radius=2.5, samples=200)
    assert np.array_equal(again[N.VO], exact[N.VO])
    with pytest.raises(InvalidParameterError, match="two calls"):
        ambient_occlusion(dimple, method=["vo", "vo_exact"], radius=2.5)
    both = ambient_occlusion(dimple, method=["vo", "po"], radius=2.5, elevations=6)
    assert np.array_equal(both[N.VO], exact[N.VO]) and N.PO in both.point_data.keys()
    assert history(both)[-1]["parameters"]["samples"] is None     # nothing sampled


def test_other_sampled_methods_draw_16_by_default(dimple, no_warning):
    from stelaevis._core.provenance import history
    from stelaevis.occlusion import ambient_occlusion

    a = ambient_occlusion(dimple, method="ao_sphere", radius=2.5)
    b = ambient_occlusion(dimple, method="ao_sphere", radius=2.5, samples=16)
    assert np.array_equal(a[N.AO_SPHERE], b[N.AO_SPHERE])
    assert history(a)[-1]["parameters"]["samples"] == 16
    assert "vo_algorithm" not in history(a)[-1]["parameters"]
    # a list with vo: vo exact, the sampled rest at 16
    mix = ambient_occlusion(dimple, method=["vo", "ao_sphere"], radius=2.5)
    assert np.array_equal(mix[N.AO_SPHERE], a[N.AO_SPHERE])
    p = history(mix)[-1]["parameters"]
    assert p["vo_algorithm"] == "exact" and p["samples"] == 16


def test_vo_exact_cli_filter_and_gui(tmp_path, dimple, no_warning):
    from stelaevis.cli import main
    from stelaevis.filters import AmbientOcclusionFilter

    src = tmp_path / "dimple.vtp"
    pv.PolyData(dimple.points, faces=dimple.faces).save(src)
    runs = {"vo_exact": ["--method", "vo_exact"], "default": [],
            "exact_word": ["--samples", "exact"], "sampled": ["--samples", "16"]}
    for name, extra in runs.items():
        assert main(["ao", str(src), "-o", str(tmp_path / f"{name}.vtp"), "--units", "mm",
                     "--radius", "2.5", "--no-progress", *extra]) == 0
    vo = {name: pv.read(tmp_path / f"{name}.vtp")[N.VO] for name in runs}
    assert np.array_equal(vo["default"], vo["vo_exact"])
    assert np.array_equal(vo["exact_word"], vo["vo_exact"])
    assert not np.array_equal(vo["sampled"], vo["vo_exact"])
    # the old GUI operation id of the exact VO opens the default VO (saved sessions)
    assert registry.operation("vo_exact").id == "vo"
    assert registry.operation("vo").arguments({})["samples"] is None
    f = AmbientOcclusionFilter()
    with pytest.warns(DEP, match="SetNormal is deprecated.*SetFrame"):
        f.SetNormal("vertex")
    assert f.GetFrame() == "vertex"
    with pytest.warns(DEP, match="normal"):
        p = tmp_path / "x.vtp"
        assert main(["ao", str(src), "-o", str(p), "--units", "mm", "--radius", "2.5",
                     "--method", "svf", "--elevations", "4", "--normal", "vertex",
                     "--no-progress"]) == 0


# --- the measurements' region: mask / region_mask / point_or_mask -> region -------------------
def test_region_keyword(no_warning):
    from stelaevis.measure import measurements as M

    slot = syn.slot(w=4.0, d=1.0, length=20.0, size=40.0, spacing=0.5)
    mask = np.asarray(slot.points)[:, 2] < -0.1
    calls = [(M.region_area, "mask", {}), (M.carving_volume, "region_mask", {}),
             (M.carving_depth, "point_or_mask", {}), (M.depth_map, "mask", {})]
    for fn, old, kw in calls:
        pos, key = fn(slot, mask, **kw), fn(slot, region=mask, **kw)
        with pytest.warns(DEP, match=rf"{fn.__name__}\({old}=.*region="):
            dep = fn(slot, **{old: mask}, **kw)
        if fn is M.depth_map:
            assert np.array_equal(pos[N.DEPTH], dep[N.DEPTH])
            assert np.array_equal(pos[N.DEPTH], key[N.DEPTH])
        else:
            assert pos.value == key.value == dep.value
            assert pos.inputs["region"] == "array"
    point = M.carving_depth(slot, region=(0.0, 0.0, 0.0))
    assert point.inputs["point"] == [0.0, 0.0, 0.0]
