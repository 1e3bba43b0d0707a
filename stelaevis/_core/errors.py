"""Error types shared by every room of stelaevis.

One exception family so the command line and the GUI can catch library failures at the action
boundary and show a message that says what went wrong and how to fix it.
"""

from __future__ import annotations

import os


class StelaevisError(Exception):
    """Base class of every error stelaevis raises on purpose."""


class MeshFileError(StelaevisError):
    """A mesh file could not be read or written.

    The message always names the file, the problem and, where one exists, the fix.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    problem : str
        What is wrong with it.
    fix : str, optional
        What to do about it (shown in parentheses).
    """

    def __init__(self, path: str | os.PathLike, problem: str, fix: str | None = None):
        self.path = os.fspath(path)
        self.problem = problem
        self.fix = fix
        msg = f"{self.path}: {problem}"
        if fix:
            msg += f" ({fix})"
        super().__init__(msg)


class InvalidMeshError(StelaevisError, ValueError):
    """The mesh is unsuitable for the requested computation; the message names the fix."""


class InvalidParameterError(StelaevisError, ValueError):
    """A parameter is out of range or inconsistent; the message names the valid range.

    Parameters
    ----------
    message : str
        What is wrong and the valid range.
    param : str, optional
        The keyword of the parameter at fault.
    suggested : optional
        A value of ``param`` that works for this input (the GUI offers it as a button).
    """

    def __init__(self, message: str = "", *, param: str | None = None, suggested=None):
        super().__init__(message)
        self.param = param
        self.suggested = suggested

    def __reduce__(self):
        # keep the suggestion when the error crosses a process boundary (the GUI's worker)
        return (_invalid_parameter, (str(self), self.param, self.suggested))


def _invalid_parameter(message, param, suggested):
    return InvalidParameterError(message, param=param, suggested=suggested)


class IllPosedError(StelaevisError):
    """The problem has no reliable answer for this input (e.g. a sherd axis on a flat piece)."""


class Cancelled(StelaevisError):
    """The user cancelled a long computation through its progress callback."""
