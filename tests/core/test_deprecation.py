"""The deprecation helper: old keyword names work for one release, with a visible warning."""

from __future__ import annotations

import subprocess
import sys
import warnings

import pytest

import stelaevis
from stelaevis._core.deprecation import StelaevisDeprecationWarning, renamed, warn_deprecated


@renamed({"old": "new"}, since="9.9")
def _f(x, *, new=1):
    """Return x and new."""
    return x, new


def test_old_name_warns_and_maps():
    with pytest.warns(StelaevisDeprecationWarning, match=r"_f\(old=\.\.\.\).*9\.9.*_f\(new="):
        assert _f(1, old=5) == (1, 5)


def test_new_name_is_silent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _f(1, new=3) == (1, 3)
        assert _f(2) == (2, 1)


def test_both_names_is_an_error():
    with pytest.raises(stelaevis.InvalidParameterError, match="new= only"):
        _f(1, old=2, new=3)


def test_wrapper_keeps_signature_and_records_renames():
    import inspect

    assert list(inspect.signature(_f).parameters) == ["x", "new"]
    assert _f.__doc__ == "Return x and new."
    assert _f.__stelaevis_renamed__ == {"old": "new"}


def test_warn_deprecated_category():
    with pytest.warns(StelaevisDeprecationWarning, match="gone"):
        warn_deprecated("gone", stacklevel=2)
    assert stelaevis.StelaevisDeprecationWarning is StelaevisDeprecationWarning
    assert issubclass(StelaevisDeprecationWarning, DeprecationWarning)


def test_shown_by_default_in_a_script():
    # a DeprecationWarning raised outside __main__ is hidden by Python; stelaevis's is shown
    code = ("import stelaevis\n"
            "from stelaevis._core.deprecation import warn_deprecated\n"
            "def lib():\n"
            "    warn_deprecated('old spelling', stacklevel=2)\n"
            "import types; m = types.ModuleType('m'); exec('def g(f): f()', m.__dict__)\n"
            "m.g(lib)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert "StelaevisDeprecationWarning: old spelling" in res.stderr
    # the user's own warning options win
    res = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True,
                         text=True, timeout=120)
    assert "old spelling" not in res.stderr


def test_names_that_left_a_package_warn_and_still_resolve():
    import stelaevis.dor
    import stelaevis.occlusion
    import stelaevis.relief
    from stelaevis.dor import curvatures, edges
    from stelaevis.occlusion import ambient
    from stelaevis.relief import threshold

    for pkg, name, module in ((stelaevis.dor, "principal", curvatures),
                              (stelaevis.dor, "mean_edge_length", curvatures),
                              (stelaevis.dor, "zero_crossings", edges),
                              (stelaevis.occlusion, "shared_tracer", ambient),
                              (stelaevis.relief, "gmm_threshold", threshold)):
        assert name not in pkg.__all__
        with pytest.warns(StelaevisDeprecationWarning, match=rf"{name} is not a public name") \
                as rec:
            obj = getattr(pkg, name)
        assert obj is getattr(module, name)
        assert rec[0].filename == __file__          # points at the caller's line
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        stelaevis.dor.nothing  # noqa: B018
