"""The capability registry: declarations agree with the functions they describe."""

from __future__ import annotations

import subprocess
import sys

import pytest

from stelaevis import registry
from stelaevis._core import names


@pytest.mark.parametrize("cap", registry.capabilities(), ids=lambda c: c.name)
def test_declaration_matches_the_function_signature(cap):
    # every declared parameter exists with the same default; no keyword is left undeclared
    assert registry.signature_problems(cap) == []


@pytest.mark.parametrize("cap", registry.capabilities(), ids=lambda c: c.name)
def test_declarations_are_complete(cap):
    assert cap.kind in registry.KINDS
    assert cap.label and cap.description, cap.name
    documented = {v for k, v in vars(names).items() if k.isupper() and isinstance(v, str)}
    for out in cap.outputs:
        assert out in documented or cap.kind == "surface" or out == "enhance_displacement", out
    for p in cap.params:
        assert p.help, f"{cap.name}.{p.name} has no help"
        if p.type in ("float", "int") and p.default not in (None, registry.REQUIRED):
            assert p.validate(p.default) == p.default
        if p.type == "choice" and p.default not in (None, registry.REQUIRED):
            assert p.default in p.choices
    if cap.accessor:
        assert cap.inputs >= 1


@pytest.mark.parametrize("op", registry.operations(), ids=lambda o: o.id)
def test_a_parameter_needs_an_optional_one_of_its_own_form(op):
    # Param.needs names a parameter shown in the same form; the GUI disables the field
    # while that one is None (the VO's sampling pattern while the VO is exact)
    shown = {p.name: p for p in op.params}
    for p in op.params:
        if p.needs:
            assert p.needs in shown, f"{op.id}.{p.name} needs {p.needs!r}, not in the form"
            assert p.needs != p.name


def test_the_exact_vo_sampling_pattern_needs_samples():
    assert registry.operation("vo").param("seed").needs == "samples"
    assert registry.operation("vo").param("samples").optional
    assert not registry.operation("vo_sampled").param("samples").optional


def test_derived_names():
    p = registry.get("curvature_coloring").param("base_scale")
    assert p.vtk_name == "BaseScale" and p.cli_flag == "--base-scale"
    assert registry.get("project").param("margin_px").cli_flag == "--margin"
    assert registry.get("read").param("path").vtk_name == "FileName"
    assert registry.get("sherd_axis").param("refine").cli_flag == "--no-refine"


def test_register_refuses_clashes_and_unknown_preset_parameters():
    cap = registry.get("curvature")
    with pytest.raises(ValueError, match="already registered"):
        registry.register(cap)
    clash = registry.Capability("other", "math:sqrt", vtk_class="CurvatureFilter",
                                accessor=False, description="x")
    with pytest.raises(ValueError, match="CurvatureFilter"):
        registry.register(clash)
    bad = registry.Capability("other", "math:sqrt", accessor=False, description="x",
                              presets=(registry.Preset("other", show=("nope",)),))
    with pytest.raises(KeyError, match="nope"):
        registry.register(bad)
    assert registry.find("other") is None
    with pytest.raises(KeyError, match="known: read"):
        registry.get("nope")


def test_the_exact_vo_spellings_are_kept():
    # samples=None ("exact", the default) is the exact VO in the CLI and the GUI's "vo"
    samples = registry.get("ambient_occlusion").param("samples")
    assert samples.optional and samples.none_label == "exact" and samples.default is None
    assert registry.operation("vo").arguments({})["samples"] is None
    assert registry.operation("vo_exact").id == "vo"
    assert not registry.operation("vo_sampled").param("samples").optional
    assert registry.operation("vo_sampled").arguments({})["samples"] == 16
    assert registry.operation("vo_paper").arguments({})["samples"] == 200


def test_registry_is_stdlib_only():
    code = ("import sys, stelaevis.registry as r; r.capabilities(); r.operations(); "
            "print(','.join(m for m in ('numpy', 'vtkmodules', 'pyvista', 'PySide6', "
            "'stelaevis.filters', 'stelaevis.gui', 'stelaevis.occlusion') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


# --- a toy capability: declared once here, it appears in every face ------------------------
def toy(mesh, *, gain: float = 1.0, progress_bar: bool = False, progress=None):
    """The height z of every vertex times ``gain`` (mm per mm), as point array ``toy_height``."""
    import numpy as np

    if progress is not None:
        progress(0.5, "toy")
    out = mesh.copy()
    out.point_data["toy_height"] = gain * np.asarray(mesh.points)[:, 2]
    return out


TOY = registry.Capability(
    "toy", toy, kind="scalar", group="Examples", label="Toy height",
    description="The height of every vertex, scaled (a test of the registry).",
    outputs=("toy_height",), vtk_class="ToyFilter", cli="toy", batch=True, gui=True,
    params=(registry.Param("gain", "float", 1.0, unit="mm", minimum=0.0, maximum=100.0,
                           step=0.5, label="Gain", help="Scale of the height"),),
)


@pytest.fixture
def toy_registered():
    registry.register(TOY)
    try:
        yield TOY
    finally:
        registry.unregister("toy")


@pytest.fixture(scope="module")
def sphere():
    from stelaevis import synthetic

    return synthetic.sphere(10.0, spacing=1.5)


def _z(mesh):
    import numpy as np

    return np.asarray(mesh.points)[:, 2]


def test_toy_is_a_function_an_accessor_method_and_a_batch_step(toy_registered, sphere,
                                                               tmp_path):
    import numpy as np

    import stelaevis
    from stelaevis.batch import load_pipeline, operations, run_batch
    from stelaevis.io.files import read, write

    assert "toy" in stelaevis.__all__ and "toy" in dir(stelaevis)
    np.testing.assert_allclose(stelaevis.toy(sphere, gain=2.0)["toy_height"], 2 * _z(sphere))
    assert "toy" in dir(sphere.stelaevis)
    np.testing.assert_allclose(sphere.stelaevis.toy(gain=3.0)["toy_height"], 3 * _z(sphere))
    assert "toy" in operations()
    with pytest.raises(Exception, match="unknown parameter"):
        load_pipeline([{"op": "toy", "gian": 2}])
    src = tmp_path / "s.vtp"
    write(sphere, src)
    res = run_batch([src], [{"op": "toy", "gain": 4.0}], tmp_path / "out", units="mm",
                    workers=1)
    assert res[0].status == "done", res[0].error
    np.testing.assert_allclose(read(res[0].outputs[0], units="mm")["toy_height"],
                               4 * _z(sphere), rtol=1e-6, atol=1e-5)


def test_toy_is_a_vtk_filter_that_reexecutes_only_on_change(toy_registered):
    import numpy as np
    from vtkmodules.vtkCommonCore import vtkCommand
    from vtkmodules.vtkFiltersCore import vtkTriangleFilter
    from vtkmodules.vtkFiltersSources import vtkSphereSource

    import stelaevis.filters as F

    assert "ToyFilter" in F.__all__
    src = vtkSphereSource()
    src.SetRadius(5.0)
    tri = vtkTriangleFilter()
    tri.SetInputConnection(src.GetOutputPort())
    f = F.ToyFilter()
    assert f.GetGain() == 1.0 and "SetGain" in F.ToyFilter.__doc__
    f.SetInputConnection(tri.GetOutputPort())
    calls = []
    f.AddObserver(vtkCommand.StartEvent, lambda *a: calls.append(1))
    f.SetGain(2.0)
    out = F.run(f)
    np.testing.assert_allclose(out["toy_height"], 2.0 * _z(out))
    F.run(f)
    f.SetGain(2.0)                # unchanged: no re-execution
    F.run(f)
    assert len(calls) == 1
    f.SetGain(5.0)                # changed: re-executes
    out = F.run(f)
    assert len(calls) == 2
    np.testing.assert_allclose(out["toy_height"], 5.0 * _z(out))


def test_toy_is_a_cli_subcommand(toy_registered, sphere, tmp_path, capsys):
    import numpy as np

    from stelaevis.cli import main
    from stelaevis.io.files import read, write

    src, out = tmp_path / "in.vtp", tmp_path / "out.vtp"
    write(sphere, src)
    with pytest.raises(SystemExit):
        main(["toy", "--help"])
    assert "--gain" in capsys.readouterr().out
    assert main(["toy", str(src), "-o", str(out), "--gain", "2", "--units", "mm",
                 "--no-progress"]) == 0
    np.testing.assert_allclose(read(out, units="mm")["toy_height"], 2 * _z(sphere),
                               rtol=1e-6, atol=1e-6)
    assert main(["toy", str(src), "-o", str(out), "--units", "mm"]) == 2    # exists


def test_unregistered_toy_leaves_no_trace():
    import stelaevis
    import stelaevis.filters as F
    from stelaevis.cli import build_parser

    registry.register(TOY)
    registry.unregister("toy")
    assert registry.find("toy") is None
    with pytest.raises(AttributeError):
        stelaevis.toy  # noqa: B018
    with pytest.raises(AttributeError):
        F.ToyFilter  # noqa: B018
    assert "toy" not in build_parser().format_help()
    assert "toy" not in [op.id for op in registry.operations()]


@pytest.mark.gui
def test_toy_is_a_gui_operation_with_a_form(toy_registered, sphere, qtbot, tmp_path,
                                            monkeypatch):
    import numpy as np

    pytest.importorskip("PySide6")
    from PySide6.QtCore import QSettings, Qt

    from stelaevis.gui.app import StelaevisWindow

    monkeypatch.setenv("STELAEVIS_GUI_HOME", str(tmp_path / "home"))
    win = StelaevisWindow(settings=QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat),
                          auto_update=False)
    win.reporter.quiet = True
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    try:
        panel = win.processing
        combo = panel.combo
        items = [combo.itemText(i) for i in range(combo.count())]
        assert "— Examples —" in items and "Toy height" in items
        assert panel._available["toy"][0], panel._available["toy"][1]
        win.ctrl.open_mesh(sphere, path=None)
        qtbot.waitUntil(lambda: win.ctrl.doc.is_open and not win.ctrl.runner.busy,
                        timeout=60000)
        combo.setCurrentIndex(combo.findData("toy"))        # as the user picks it
        assert list(panel.fields) == ["gain"]
        editor = panel.fields["gain"].editor
        assert editor.value() == 1.0 and editor.suffix() == " mm"
        editor.setValue(2.5)
        n = len(win.ctrl.doc.layers)
        qtbot.mouseClick(panel.run_button, Qt.LeftButton)
        qtbot.waitUntil(lambda: len(win.ctrl.doc.layers) == n + 1, timeout=60000)
        assert not win.reporter.history, win.reporter.history
        lay = win.ctrl.doc.layers[-1]
        assert lay.operation == "toy" and lay.array == "toy_height"
        assert lay.params == {"gain": 2.5}
        np.testing.assert_allclose(lay.data["toy_height"], 2.5 * _z(sphere), rtol=1e-6)
    finally:
        win.ctrl.cancel()
        win.ctrl.runner.wait(30000)
        win.close()
