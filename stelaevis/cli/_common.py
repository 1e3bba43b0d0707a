"""Helpers shared by the subcommands.

Input/output arguments, loading, saving, progress, and the options of a capability's declared
parameters (:func:`add_params`, :func:`arguments`).
"""

from __future__ import annotations

import argparse
import os

from stelaevis import registry


def add_input(p: argparse.ArgumentParser, nargs=None) -> None:
    p.add_argument("input", nargs=nargs,
                   help="mesh file (PLY, OBJ, STL, OFF, VTP/VTK/VTU, glTF/GLB)")
    add_params(p, "read", only=("units",))


def add_output(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("-o", "--output", required=required,
                   help="output mesh file (PLY keeps scalars and colours; also VTP, GLB, OBJ)")
    p.add_argument("--overwrite", action="store_true", help="replace OUTPUT if it exists")


def add_progress(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")


def load(args):
    """Read ``args.input``; warnings (e.g. the units guess) become one-line notes."""
    import sys
    import warnings

    from stelaevis.io.files import read

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = read(args.input, units=args.units, verbose=True)
    for w in caught:
        text = " ".join(str(w.message).split())
        print(f"stelaevis: note: {text}", file=sys.stderr)
    return mesh


def save(mesh, args, path: str | None = None) -> str:
    from stelaevis.io.files import write

    path = path or args.output
    write(mesh, path, overwrite=getattr(args, "overwrite", False))
    print(f"wrote {os.path.abspath(path)}")
    return path


def vec3(text, name: str) -> list[float]:
    """Parse ``X,Y,Z`` from the command line; a clear error names the option otherwise."""
    from stelaevis._core.errors import InvalidParameterError

    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError:
        vals = []
    if len(vals) != 3:
        raise InvalidParameterError(f"{name} must be three numbers X,Y,Z, got {text!r}")
    return vals


# --- options from the capability declarations (stelaevis.registry) -------------------------
def _cap(cap) -> registry.Capability:
    return registry.get(cap) if isinstance(cap, str) else cap


def _selected(cap: registry.Capability, only=None, skip=()) -> list[registry.Param]:
    return [p for p in cap.cli_params
            if (only is None or p.name in only) and p.name not in skip]


def _show(p: registry.Param, value) -> str:
    if value is None:
        return p.none_label or "none"
    if isinstance(value, (tuple, list)):
        return " ".join(str(v) for v in value) if p.cli_nargs else ",".join(
            str(v) for v in value)
    return str(value)


def _help(entries: list[tuple[registry.Capability, registry.Param]], default) -> str:
    p = entries[0][1]
    text = p.help.rstrip(". ")
    if p.type == "bool":
        if p.default is True:
            text = "do not " + text[:1].lower() + text[1:]
        return text.replace("%", "%%")
    notes = [p.unit] if p.unit else []
    defaults = [(cap, q.default) for cap, q in entries]
    if any(d != defaults[0][1] for _, d in defaults):
        notes.append("default " + ", ".join(f"{_show(p, d)} for {cap.name}"
                                            for cap, d in defaults))
    elif p.required:
        notes.append("required")
    else:
        notes.append(f"default {_show(p, default)}")
    if p.optional and p.type in ("int", "float") and p.none_label and default is not None:
        notes.append(f"'{p.none_label}' for None")
    return f"{text} [{'; '.join(notes)}]".replace("%", "%%")


def add_params(p: argparse.ArgumentParser, *caps, only=None, skip=()) -> None:
    """Add one option per command-line parameter of the capabilities ``caps`` (names).

    The option string, type, default, choices and help (with the unit) are those of the
    declaration in :mod:`stelaevis.registry`. A parameter several capabilities share gets one
    option; where their defaults differ its default is None (each function's own default,
    applied by :func:`arguments`). Optional numbers and ``X,Y,Z`` vectors are kept as text
    and converted by :func:`arguments`, which names the option in its error.
    """
    merged: dict[str, list[tuple[registry.Capability, registry.Param]]] = {}
    for cap in map(_cap, caps):
        for prm in _selected(cap, only, skip):
            merged.setdefault(prm.name, []).append((cap, prm))
    for name, entries in merged.items():
        prm = entries[0][1]
        values = [q.default for _, q in entries]
        default = None if prm.required or any(v != values[0] for v in values) else prm.default
        kw: dict = {"dest": name, "default": default, "help": _help(entries, default)}
        if prm.type == "bool":
            kw["action"] = "store_false" if prm.default is True else "store_true"
        elif prm.type == "choice":
            choices: list = []
            for _, q in entries:
                choices += [c for c in q.choices if c not in choices]
            kw["choices"] = choices
        elif prm.type == "vector" and prm.cli_nargs:
            kw.update(type=float, nargs=prm.size or "+")
        elif prm.type in ("int", "float") and not prm.optional:
            kw["type"] = int if prm.type == "int" else float
        if prm.metavar is not None and prm.type != "bool":
            kw["metavar"] = prm.metavar
        p.add_argument(prm.cli_flag, **kw)
        # the old spelling of a renamed parameter: hidden, same value, a warning (arguments())
        for old in sorted({o for cap, _ in entries for o, n in cap.renamed.items() if n == name}):
            flag = "--" + old.replace("_", "-")
            if flag != prm.cli_flag:
                p.add_argument(flag, **{**kw, "dest": _RENAMED + old,
                                        "default": argparse.SUPPRESS, "help": argparse.SUPPRESS})


#: ``args`` attribute prefix of the hidden option of a parameter's old name.
_RENAMED = "_renamed_"


def _take_renamed(args: argparse.Namespace, cap: registry.Capability, p: registry.Param) -> None:
    """Move the value of a renamed parameter's old option to the new one, with a warning."""
    from stelaevis._core.deprecation import warn_deprecated
    from stelaevis._core.errors import InvalidParameterError

    for old, new in cap.renamed.items():
        if new != p.name or not hasattr(args, _RENAMED + old):
            continue
        value = getattr(args, _RENAMED + old)
        delattr(args, _RENAMED + old)
        flag = "--" + old.replace("_", "-")
        current = getattr(args, p.name, None)
        if current is not None and current != p.default:
            raise InvalidParameterError(f"give {p.cli_flag} only ({flag} is its old name)")
        warn_deprecated(f"{flag} is deprecated since stelaevis {cap.since}: use {p.cli_flag}",
                        stacklevel=2)
        setattr(args, p.name, value)


def _convert(p: registry.Param, raw):
    from stelaevis._core.errors import InvalidParameterError

    if raw is None:
        if p.required:
            raise InvalidParameterError(f"{p.cli_flag} is required: {p.help}")
        return p.default           # the function's own default (a shared option's is None)
    if isinstance(raw, list):
        return tuple(raw) if isinstance(p.default, tuple) else raw
    if not isinstance(raw, str) or p.type not in ("int", "float", "vector"):
        return raw
    word = raw.strip().lower()
    if p.optional and word in {"none", p.none_label.lower()} - {""}:
        return None
    if p.type == "vector":
        if p.size == 3:
            return vec3(raw, p.cli_flag)
        try:
            return [float(v) for v in raw.split(",")]
        except ValueError:
            raise InvalidParameterError(
                f"{p.cli_flag} must be numbers separated by commas, got {raw!r}") from None
    try:
        return int(raw) if p.type == "int" else float(raw)
    except ValueError:
        what = "an integer" if p.type == "int" else "a number"
        alt = f" or {p.none_label!r}" if p.optional and p.none_label else ""
        raise InvalidParameterError(f"{p.cli_flag} must be {what}{alt}, got {raw!r}") from None


def arguments(args: argparse.Namespace, cap, only=None, skip=()) -> dict:
    """The keyword arguments of ``cap``'s function from the parsed options.

    The keyword arguments of ``cap``'s function from the options :func:`add_params` added
    (converted: numbers, the "none" word of optional ones, vectors; errors name the option).
    A value given under a renamed parameter's old option is taken, with a warning.
    """
    cap = _cap(cap)
    out = {}
    for p in _selected(cap, only, skip):
        _take_renamed(args, cap, p)
        if hasattr(args, p.name):
            out[p.name] = _convert(p, getattr(args, p.name))
    return out


def call(args: argparse.Namespace, cap, *inputs, **extra):
    """Call ``cap``'s function on ``inputs`` with the parsed options.

    Call ``cap``'s function on ``inputs`` with :func:`arguments` (positional parameters
    passed in their order) and ``extra`` keywords (``progress_bar``...).
    """
    cap = _cap(cap)
    kwargs = arguments(args, cap)
    positional = [kwargs.pop(p.name) for p in cap.params if p.positional and p.name in kwargs]
    return registry.resolve(cap)(*inputs, *positional, **kwargs, **extra)


# --- out-of-core runs (stelaevis.tiles) of the capabilities declared with tiles= -----------
def add_tiles(p: argparse.ArgumentParser, *caps) -> None:
    """Add ``--tiles``, ``--scheduler``, ``--workers``, ``--memory-limit`` for ``caps``.

    Only capabilities whose declaration names a tile specification (``tiles=``) can run tiled;
    the halo and the tile plan come from their declared parameters (:mod:`stelaevis.tiles`).
    """
    names = [c.name for c in map(_cap, caps) if c.tiles]
    if not names:
        return
    g = p.add_argument_group(
        "big meshes", "process a binary PLY of any size out of core: spatial tiles with halos "
                      "(derived from the parameters) on a Dask cluster; occlusion and the "
                      "curvature colouring equal the in-core results, the relief has its "
                      "tiles' base levels reconciled (docs/scale.md)")
    g.add_argument("--tiles", default=None, metavar="auto|N",
                   help="run tile by tile: 'auto' (tiles as large as --memory-limit allows) or "
                        "at least N tiles; the input must be a binary PLY in mm, the output a "
                        ".ply (the input's geometry with the results) or a folder of .npy "
                        "arrays; finished tiles are kept in OUTPUT.tiles/ and reused by a rerun")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a local cluster of "
                        "--workers processes; 'serial': the tiles one after the other here)")
    g.add_argument("--workers", type=int, default=2,
                   help="processes of the local cluster [default 2]")
    g.add_argument("--memory-limit", default="4GB",
                   help="memory per worker, which sizes the tiles [default 4GB]")
    g.add_argument("--threads-per-worker", type=int, default=1,
                   help="Embree and numba threads per worker [default 1]")


def run_tiles(args: argparse.Namespace, cap, **extra):
    """Run ``cap`` tile by tile on ``args.input`` with the parsed options; returns its result.

    The keyword arguments are :func:`arguments` (the declared parameters) and ``extra``.
    """
    from stelaevis._core.errors import InvalidParameterError
    from stelaevis.tiles import run_tiled

    cap = _cap(cap)
    if getattr(args, "units", "auto") not in ("auto", "mm"):
        raise InvalidParameterError(
            f"--tiles reads the file as it is, in mm (not --units {args.units}): convert it "
            "first, e.g. stelaevis clean IN --units m -o IN_mm.ply")
    tiles = str(args.tiles).strip().lower()
    if tiles != "auto":
        try:
            tiles = int(tiles)
        except ValueError:
            raise InvalidParameterError(
                f"--tiles must be 'auto' or a number of tiles, got {args.tiles!r}") from None
    params = {**arguments(args, cap), **extra}
    res = run_tiled(args.input, cap.name, params, args.output, tiles=tiles,
                    scheduler=args.scheduler, workers=args.workers,
                    memory_limit=args.memory_limit,
                    threads_per_worker=args.threads_per_worker,
                    progress_bar=not getattr(args, "no_progress", False),
                    overwrite=getattr(args, "overwrite", False))
    peak = max([res.peak_rss, *res.worker_peak_rss.values()])
    print(f"{res.n_tiles} tiles (halo {res.halo:.3g} mm): {len(res.computed)} computed, "
          f"{len(res.reused)} reused; {res.seconds:.0f} s, peak memory of a process "
          f"{peak / 1e9:.2f} GB")
    print(f"wrote {res.out_path}")
    return res
