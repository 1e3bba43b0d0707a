"""The architecture as rules on the import graph (STYLE.md, "The three rooms"; issue 13).

Every module of the three rooms (``stelaevis/``, ``filters/`` as ``stelaevis.filters``,
``gui/`` as ``stelaevis.gui``, mapped as in ``pyproject.toml``) is parsed with :mod:`ast`;
nothing is imported. An import is *module-level* when it runs while its module is imported (the
module body, class bodies, ``try``/``if`` blocks), *function-level* inside a function or lambda;
imports under ``if TYPE_CHECKING:`` never run and are left out. ``from a.b import c`` names the
module ``a.b.c`` when that is a module of the rooms, else ``a.b``. Importing ``a.b.c`` from a
module outside the package ``a.b`` first runs ``a/b/__init__.py``: the graph has that edge too.

Rules
-----
1. No import cycle, neither among the module-level imports nor when the function-level ones are
   counted too. A function-level cycle is still two modules that need each other (the layering
   is wrong, only the failure is deferred to a call); issue 13's example,
   ``dor.curvatures`` <-> ``dor._rusinkiewicz``, was one, and there is none left.
2. ``stelaevis/`` (science and plumbing) imports neither ``stelaevis.filters`` nor
   ``stelaevis.gui`` nor Qt (PySide6, pyvistaqt, qtpy, PyQt), at any level, and names no filter
   or GUI module by string (``"stelaevis.filters.x:Name"``) except in :data:`NAMES_BY_STRING`.
   It may import ``vtkmodules`` directly (``io`` reads and writes VTK files with it), never
   through the filters.
3. Documents are written by ``stelaevis.documents`` (and the CLI) only: no other module of
   ``stelaevis/`` imports a document library (:data:`DOCUMENT_LIBRARIES`: matplotlib, Pillow,
   tifffile, ezdxf) or holds SVG markup (a string with ``<svg``).
4. ``stelaevis.documents`` imports nothing of the science: only ``stelaevis._core`` and
   itself (the science calls the writers, the writers read the objects they are given).
5. ``filters/`` never imports Qt or the GUI; ``gui/`` is the only room that imports PySide6
   or pyvistaqt.
"""

from __future__ import annotations

import ast
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

QT = ("PySide6", "PySide2", "PyQt5", "PyQt6", "qtpy", "pyvistaqt")
DOCUMENT_LIBRARIES = ("matplotlib", "PIL", "tifffile", "ezdxf")
#: modules of stelaevis/ allowed to name filter/GUI modules in strings, and why (none: the
#: registry names a filter by its class name only, which stelaevis.filters resolves)
NAMES_BY_STRING: dict[str, str] = {}
_FILTER_OR_GUI_PATH = re.compile(r"stelaevis\.(filters|gui)(\.\w+)*(:\w+)?")


@dataclass(frozen=True)
class Import:
    module: str         # the importing module
    target: str         # the module named (see the module docstring)
    line: int
    function_level: bool


class Project:
    """The modules of some rooms (``{package name: folder}``) and their imports, from source."""

    def __init__(self, rooms: dict[str, Path]):
        self.rooms = rooms
        self.files: dict[str, tuple[Path, bool]] = {}       # name: (path, is a package)
        nested = {name for name in rooms if "." in name}
        for top, root in rooms.items():
            for path in sorted(root.rglob("*.py")):
                parts = list(path.relative_to(root).with_suffix("").parts)
                if "__pycache__" in parts:
                    continue
                is_pkg = parts[-1] == "__init__"
                if is_pkg:
                    parts = parts[:-1]
                name = ".".join([top, *parts])
                if any(name == n or name.startswith(n + ".") for n in nested if n != top):
                    continue        # a folder mapped as another room (none today)
                self.files[name] = (path, is_pkg)
        self._trees: dict[str, ast.Module] = {}

    def room_of(self, name: str) -> str:
        return max((r for r in self.rooms if name == r or name.startswith(r + ".")), key=len)

    def tree(self, name: str) -> ast.Module:
        if name not in self._trees:
            path = self.files[name][0]
            self._trees[name] = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        return self._trees[name]

    def imports(self, name: str) -> list[Import]:
        is_pkg = self.files[name][1]
        package = name if is_pkg else name.rpartition(".")[0]
        found: list[Import] = []

        def visit(node: ast.AST, in_function: bool) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.If) and _is_type_checking(child.test):
                    for stmt in child.orelse:
                        visit_one(stmt, in_function)
                    continue
                visit_one(child, in_function)

        def visit_one(child: ast.AST, in_function: bool) -> None:
            if isinstance(child, ast.Import):
                for alias in child.names:
                    found.append(Import(name, alias.name, child.lineno, in_function))
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[:len(base) - (child.level - 1)]
                    mod = ".".join(base + ([child.module] if child.module else []))
                else:
                    mod = child.module or ""
                for alias in child.names:
                    sub = f"{mod}.{alias.name}"
                    found.append(Import(name, sub if sub in self.files else mod, child.lineno,
                                        in_function))
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                      ast.Lambda))
            visit(child, inner)

        visit(self.tree(name), False)
        return found

    def all_imports(self) -> list[Import]:
        return [imp for name in self.files for imp in self.imports(name)]

    def graph(self, *, function_level: bool) -> dict[str, set[str]]:
        """Edges between the rooms' modules (with the package ``__init__`` edges)."""
        g: dict[str, set[str]] = {name: set() for name in self.files}
        for imp in self.all_imports():
            if imp.function_level and not function_level:
                continue
            target = imp.target
            while target and target not in self.files:    # "from pkg.mod import name"
                target = target.rpartition(".")[0]
            if not target:
                continue                                    # not ours
            g[imp.module].add(target)
            parts = target.split(".")
            for k in range(1, len(parts)):
                ancestor = ".".join(parts[:k])
                inside = imp.module == ancestor or imp.module.startswith(ancestor + ".")
                if ancestor in self.files and not inside:
                    g[imp.module].add(ancestor)
            g[imp.module].discard(imp.module)
        return g

    def strings(self, name: str) -> list[tuple[int, str]]:
        """String constants of a module, docstrings and other bare strings left out."""
        bare = {id(node.value) for node in ast.walk(self.tree(name))
                if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)}
        return [(node.lineno, node.value) for node in ast.walk(self.tree(name))
                if isinstance(node, ast.Constant) and isinstance(node.value, str)
                and id(node) not in bare]


def _is_type_checking(test: ast.AST) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return sorted(out)


def _rooms() -> dict[str, Path]:
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    return {name: REPO / folder for name, folder in cfg["package-dir"].items()}


@pytest.fixture(scope="module")
def project() -> Project:
    return Project(_rooms())


def _top(target: str) -> str:
    return target.split(".")[0]


def _where(imports) -> list[str]:
    return sorted(f"{i.module}:{i.line} imports {i.target}"
                  + (" (in a function)" if i.function_level else "") for i in imports)


# ----------------------------------------------------------------------------- 1. cycles
def test_no_import_cycle_at_module_level(project):
    found = cycles(project.graph(function_level=False))
    assert not found, f"import cycles among module-level imports: {found}"


def test_no_import_cycle_with_function_level_imports(project):
    found = cycles(project.graph(function_level=True))
    assert not found, (
        f"import cycles when function-level imports count: {found}; move what both modules "
        "need into a lower module instead of importing inside a function")


# ----------------------------------------------------------------------------- 2. science room
def test_science_never_imports_filters_gui_or_qt(project):
    bad = [i for i in project.all_imports() if project.room_of(i.module) == "stelaevis"
           and (i.target.startswith(("stelaevis.filters", "stelaevis.gui"))
                or _top(i.target) in QT + ("filters", "gui"))]
    assert not bad, "stelaevis/ must not import the filters, the GUI or Qt:\n" + "\n".join(
        _where(bad))


def test_science_names_no_filter_or_gui_module(project):
    bad = [f"{name}:{line} names {value!r}" for name in project.files
           if project.room_of(name) == "stelaevis" and name not in NAMES_BY_STRING
           for line, value in project.strings(name) if _FILTER_OR_GUI_PATH.fullmatch(value)]
    assert not bad, "stelaevis/ names filter/GUI modules (import them from the filters or the "\
        "GUI instead, or say why in NAMES_BY_STRING):\n" + "\n".join(bad)


# ----------------------------------------------------------------------------- 3-4. documents
def _writes_documents(name: str) -> bool:
    return name.startswith(("stelaevis.documents", "stelaevis.cli"))


def test_only_documents_import_document_libraries(project):
    bad = [i for i in project.all_imports() if project.room_of(i.module) == "stelaevis"
           and _top(i.target) in DOCUMENT_LIBRARIES and not _writes_documents(i.module)]
    assert not bad, "document libraries outside stelaevis.documents (move the writer there):\n" \
        + "\n".join(_where(bad))


def test_only_documents_hold_svg_markup(project):
    bad = [f"{name}:{line}" for name in project.files
           if project.room_of(name) == "stelaevis" and not _writes_documents(name)
           for line, value in project.strings(name) if "<svg" in value]
    assert not bad, f"SVG written outside stelaevis.documents: {bad}"


def test_documents_import_no_science(project):
    bad = [i for i in project.all_imports() if i.module.startswith("stelaevis.documents")
           and _top(i.target) == "stelaevis"
           and not i.target.startswith(("stelaevis._core", "stelaevis.documents"))]
    assert not bad, "stelaevis.documents reads the objects it is given; it imports only " \
        "stelaevis._core:\n" + "\n".join(_where(bad))


def test_documents_are_a_package_of_the_wheel(project):
    assert "stelaevis.documents" in project.files
    assert project.files["stelaevis.documents"][1]


# ----------------------------------------------------------------------------- 5. Qt rooms
def test_filters_never_import_qt_or_the_gui(project):
    bad = [i for i in project.all_imports() if project.room_of(i.module) == "stelaevis.filters"
           and (_top(i.target) in QT or i.target.startswith("stelaevis.gui"))]
    assert not bad, "filters/ must not import Qt or the GUI:\n" + "\n".join(_where(bad))


def test_only_the_gui_imports_pyside_and_pyvistaqt(project):
    users = {project.room_of(i.module) for i in project.all_imports()
             if _top(i.target) in ("PySide6", "pyvistaqt")}
    assert users <= {"stelaevis.gui"}, f"rooms importing PySide6/pyvistaqt: {sorted(users)}"
    assert users == {"stelaevis.gui"}, "the GUI imports no PySide6: is gui/ still parsed?"


# ----------------------------------------------------------------------------- the rules' tools
def test_the_parser_sees_cycles_rooms_and_type_checking(tmp_path):
    """The tools above on a small made-up tree: they do find what the rules forbid."""
    root = tmp_path / "stelaevis"
    (root / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "",
        "a.py": "from stelaevis import b\n",
        "b.py": "def f():\n    from stelaevis.a import x\n    return x\n",
        "c.py": ("from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n"
                 "    from stelaevis.d import D\n"),
        "d.py": "import stelaevis.c\n\n\nclass K:\n    def m(self):\n"
                "        import PySide6.QtWidgets\n",
        "sub/__init__.py": "from stelaevis.sub import e\n",
        "sub/e.py": "S = '<svg width=\"1mm\"/>'\nT = 'stelaevis.filters.x:F'\n",
        "f.py": "from stelaevis.sub.e import S\n",
    }
    for rel, text in files.items():
        (root / rel).write_text(text)
    p = Project({"stelaevis": root})
    assert cycles(p.graph(function_level=False)) == []
    assert cycles(p.graph(function_level=True)) == [["stelaevis.a", "stelaevis.b"]]
    assert "stelaevis.d" not in p.graph(function_level=True)["stelaevis.c"]   # TYPE_CHECKING
    # importing stelaevis.sub.e from outside runs stelaevis/sub/__init__.py first
    assert p.graph(function_level=False)["stelaevis.f"] == {"stelaevis.sub", "stelaevis.sub.e"}
    assert p.graph(function_level=False)["stelaevis.sub"] == {"stelaevis.sub.e"}
    qt = [i for i in p.all_imports() if _top(i.target) in QT]
    assert [(i.module, i.function_level) for i in qt] == [("stelaevis.d", True)]
    strings = [v for _, v in p.strings("stelaevis.sub.e")]
    assert any("<svg" in v for v in strings)
    assert any(_FILTER_OR_GUI_PATH.fullmatch(v) for v in strings)
