"""Old spellings of keyword arguments, accepted for one release with a warning.

A public function whose keyword was renamed keeps working with the old name::

    @renamed({"base_radius": "base_scale"}, since="0.2")
    def curvature_coloring(mesh, *, base_scale=None): ...

``curvature_coloring(mesh, base_radius=20)`` then warns with
:class:`StelaevisDeprecationWarning` (shown by default: the filter is set in
``stelaevis/__init__.py``) and calls ``curvature_coloring(mesh, base_scale=20)``; giving both
names is an error.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable

from stelaevis._core.errors import InvalidParameterError


class StelaevisDeprecationWarning(DeprecationWarning):
    """A stelaevis spelling that still works for one release; the message names the new one."""


def renamed(old_to_new: dict[str, str], *, since: str) -> Callable:
    """Accept the old keyword names of a function for one release, with a warning.

    Parameters
    ----------
    old_to_new : dict of str to str
        Old keyword name to the new one.
    since : str
        The version that introduced the new names (stated in the warning).

    Returns
    -------
    callable
        A decorator; the wrapped function keeps its signature and docstring, and records the
        renames in ``__stelaevis_renamed__``.
    """

    def decorate(func: Callable) -> Callable:
        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            for old, new in old_to_new.items():
                if old in kwargs:
                    if new in kwargs:
                        raise InvalidParameterError(
                            f"{func.__name__}: give {new}= only ({old}= is its old name)")
                    warnings.warn(
                        f"{func.__name__}({old}=...) is deprecated since stelaevis {since}: "
                        f"call {func.__name__}({new}=...)",
                        StelaevisDeprecationWarning, stacklevel=2)
                    kwargs[new] = kwargs.pop(old)
            return func(*args, **kwargs)

        wrapper.__stelaevis_renamed__ = dict(old_to_new)
        return wrapper

    return decorate


def warn_deprecated(message: str, *, stacklevel: int = 3) -> None:
    """Warn that a value or spelling is deprecated (:class:`StelaevisDeprecationWarning`).

    Parameters
    ----------
    message : str
        What is deprecated and what to write instead.
    stacklevel : int
        Passed to :func:`warnings.warn` (3: the caller of the public function).
    """
    warnings.warn(message, StelaevisDeprecationWarning, stacklevel=stacklevel)


def moved(package: str, names: dict[str, str], *, since: str) -> Callable[[str], object]:
    """A package's ``__getattr__`` for names that left its public names, for one release.

    Parameters
    ----------
    package : str
        The package (``"stelaevis.dor"``).
    names : dict of str to str
        Old public name -> the module that still defines it (``"stelaevis.dor.curvatures"``).
    since : str
        The version that dropped them (stated in the warning).

    Returns
    -------
    callable
        ``__getattr__(name)``: the object from its module, with a
        :class:`StelaevisDeprecationWarning`; ``AttributeError`` for any other name.
    """
    import importlib

    def __getattr__(name: str):
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        warn_deprecated(f"{package}.{name} is not a public name since stelaevis {since}: it is "
                        f"an internal step, importable from {module} (which may change)",
                        stacklevel=3)
        return getattr(importlib.import_module(module), name)

    return __getattr__
