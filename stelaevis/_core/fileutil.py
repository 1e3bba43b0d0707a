"""Atomic file output: every stelaevis writer goes through here.

A file is written to a temporary name in the same folder, then renamed over the target with
``os.replace``; on any error the temporary file is removed. So a failed or interrupted write
never leaves a half-written output, and an existing file stays untouched until the new one is
complete.

Every public writer takes ``overwrite=False`` and calls :func:`refuse_existing` before it
computes anything: an existing file is replaced only when the caller says so.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator


def refuse_existing(path: str | os.PathLike, overwrite: bool) -> str:
    """``path`` as a string; :class:`~stelaevis.MeshFileError` if it exists and not ``overwrite``.

    The message names the file and the fix (``overwrite=True``, ``--overwrite`` on the command
    line).
    """
    path = os.fspath(path)
    if not overwrite and os.path.exists(path):
        from stelaevis._core.errors import MeshFileError

        raise MeshFileError(path, "already exists; refusing to overwrite it",
                            "choose another name, or pass overwrite=True (--overwrite)")
    return path


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, suffix: str = "", *,
                  makedirs: bool = False) -> Iterator[str]:
    """Yield a temporary path next to ``path``; on success it replaces ``path`` atomically.

    ``suffix`` ends the temporary name (writers that choose the format by extension need it);
    ``makedirs`` creates the folder first.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    if makedirs:
        os.makedirs(directory, exist_ok=True)
    base = os.path.basename(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=f".tmp{suffix}", dir=directory)
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def atomic_write(path: str | os.PathLike, write: Callable[[str], object], *,
                 makedirs: bool = True) -> str:
    """Call ``write(tmp_path)`` and move the result to ``path`` atomically; returns ``path``.

    The temporary name keeps ``path``'s extension.
    """
    path = os.fspath(path)
    with atomic_output(path, suffix=os.path.splitext(path)[1], makedirs=makedirs) as tmp:
        write(tmp)
    return path


def atomic_write_text(path: str | os.PathLike, text: str, *, makedirs: bool = True) -> str:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically; returns ``path``."""

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    return atomic_write(path, write, makedirs=makedirs)
