"""One consistent API (issue 13): every public name is annotated and has a numpydoc docstring.

Public: ``stelaevis.<x>`` (the eager names and the lazy capability functions) and the
``__all__`` of the subpackages below; the ``mesh.stelaevis`` accessor's methods are the
capabilities' functions, so they are among them. For each public function: a numpydoc
docstring (parsed by ``numpydoc.docscrape`` without a warning) whose Parameters section lists
exactly its parameters (``self``, ``*args`` and ``**kwargs`` aside), a Returns section unless
it returns None, a Raises section when its body raises a stelaevis error itself, and type
annotations on every parameter and the return. Each public class: a docstring whose Parameters
section lists its constructor's parameters. The mesh-in, mesh-out capabilities are annotated
``pv.PolyData -> pv.PolyData``.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import textwrap
import warnings

import pytest

import stelaevis
from stelaevis import registry
from stelaevis._core import errors

numpydoc = pytest.importorskip("numpydoc.docscrape")

PACKAGES = ("io", "occlusion", "dor", "relief", "measure", "documents", "registry", "samples",
            "synthetic", "evaluate", "batch", "relight")
STELAEVIS_ERRORS = {n for n, v in vars(errors).items()
                    if inspect.isclass(v) and issubclass(v, errors.StelaevisError)}


def public_names() -> dict[str, object]:
    """Qualified public name -> object (functions, classes, constants, modules)."""
    out = {f"stelaevis.{n}": getattr(stelaevis, n) for n in stelaevis.__all__}
    for pkg in PACKAGES:
        mod = importlib.import_module(f"stelaevis.{pkg}")
        assert hasattr(mod, "__all__"), f"stelaevis.{pkg} has no __all__"
        for n in mod.__all__:
            out[f"stelaevis.{pkg}.{n}"] = getattr(mod, n)
    for cap in registry.capabilities("accessor"):
        out[f"mesh.stelaevis.{cap.name}"] = registry.resolve(cap)
    return out


def _callables() -> dict[str, object]:
    seen: dict[int, tuple[str, object]] = {}
    for name, obj in sorted(public_names().items(), key=lambda kv: (kv[0].startswith("mesh."),
                                                                     kv[0])):
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and id(obj) not in seen:
            seen[id(obj)] = (name, obj)
    return dict(seen.values())


CALLABLES = _callables()
FUNCTIONS = {k: v for k, v in CALLABLES.items() if inspect.isfunction(v)}
CLASSES = {k: v for k, v in CALLABLES.items() if inspect.isclass(v)}


def _doc(obj) -> numpydoc.NumpyDocString:
    text = inspect.getdoc(obj)
    assert text, "no docstring"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return numpydoc.NumpyDocString(text)


def _documented(section) -> list[str]:
    names = []
    for p in section:
        names += [n.strip().lstrip("*") for n in p.name.split(",") if n.strip()]
    return names


def _params(sig: inspect.Signature) -> list[str]:
    return [p.name for p in sig.parameters.values()
            if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def _raises_stelaevis_error(fn) -> bool:
    """Whether the function's own body raises a stelaevis error (``raise XError(...)``) that
    can leave it (not inside a ``try`` whose handler catches every exception)."""
    try:
        src = textwrap.dedent(inspect.getsource(inspect.unwrap(fn)))
    except (OSError, TypeError):
        return False
    body = ast.parse(src).body[0]

    def catches_all(node: ast.Try) -> bool:
        return any(h.type is None or getattr(h.type, "id", "") in ("Exception", "BaseException")
                   for h in node.handlers)

    def visit(node, guarded: bool) -> bool:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda,
                                  ast.ClassDef)):
                continue
            if isinstance(child, ast.Raise) and child.exc is not None and not guarded:
                exc = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
                name = exc.attr if isinstance(exc, ast.Attribute) else getattr(exc, "id", None)
                if name in STELAEVIS_ERRORS:
                    return True
            if isinstance(child, ast.Try):
                inner = guarded or catches_all(child)
                if any(visit(n, inner) for n in child.body):
                    return True
                rest = [*child.handlers, *child.orelse, *child.finalbody]
                if any(visit(n, guarded) for n in rest):
                    return True
                continue
            if visit(child, guarded):
                return True
        return False

    return visit(body, False)


def test_the_public_api_is_what_the_packages_declare():
    names = public_names()
    assert len(names) > 150
    for pkg in PACKAGES:
        mod = importlib.import_module(f"stelaevis.{pkg}")
        assert sorted(mod.__all__) == sorted(set(mod.__all__)), pkg
        for n in mod.__all__:
            assert not n.startswith("_"), f"stelaevis.{pkg}.{n}"


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_function_docstring_and_annotations(name):
    fn = FUNCTIONS[name]
    sig = inspect.signature(fn)
    doc = _doc(fn)
    assert doc["Summary"], f"{name}: no summary line"
    documented = _documented(doc["Parameters"])
    assert sorted(documented) == sorted(_params(sig)), \
        f"{name}: Parameters documents {documented}, the signature has {_params(sig)}"
    returns_none = sig.return_annotation in (None, "None")
    if not returns_none:
        assert doc["Returns"] or doc["Yields"], f"{name}: no Returns section"
    if _raises_stelaevis_error(fn):
        assert doc["Raises"], f"{name}: raises a stelaevis error but has no Raises section"
    missing = [p.name for p in sig.parameters.values()
               if p.name not in ("self", "cls") and p.annotation is inspect.Parameter.empty]
    assert not missing, f"{name}: parameters without annotation: {missing}"
    assert sig.return_annotation is not inspect.Signature.empty, f"{name}: no return annotation"


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_class_docstring(name):
    cls = CLASSES[name]
    doc = _doc(cls)
    assert doc["Summary"], f"{name}: no summary line"
    if issubclass(cls, BaseException) and not any(
            "__init__" in vars(c) for c in cls.__mro__ if c.__module__.startswith("stelaevis")):
        return                                  # the message only
    params = [p for p in _params(inspect.signature(cls)) if not p.startswith("_")]
    documented = _documented(doc["Parameters"]) + _documented(doc["Attributes"])
    assert sorted(set(params) - set(documented)) == [], \
        f"{name}: constructor parameters not documented: {sorted(set(params) - set(documented))}"


def test_mesh_capabilities_are_polydata_to_polydata():
    for cap in registry.capabilities():
        if cap.inputs != 1 or cap.kind not in ("scalar", "surface", "lines"):
            continue
        sig = inspect.signature(registry.resolve(cap))
        first = next(iter(sig.parameters.values()))
        assert "PolyData" in str(first.annotation), f"{cap.name}: {first.annotation}"
        # a line capability returns polylines, or a Section its filter turns into them
        allowed = ("PolyData", "Section") if cap.kind == "lines" else ("PolyData",)
        assert any(t in str(sig.return_annotation) for t in allowed), \
            f"{cap.name}: {sig.return_annotation}"


def test_stelaevis_imports_stay_light():
    # annotations are strings (from __future__ import annotations) with pyvista imported under
    # TYPE_CHECKING: importing stelaevis loads neither pyvista nor numpy
    import subprocess
    import sys

    code = ("import sys, stelaevis; stelaevis.__all__; "
            "print(','.join(m for m in ('pyvista', 'vtkmodules', 'PySide6') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
