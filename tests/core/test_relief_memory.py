"""The relief pipeline's page-size switch (stelaevis.relief._memory): numpy's advice off inside."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis._core import names as N
from stelaevis.relief import _memory
from stelaevis.relief import extraction as relief


def _advice() -> bool:
    """numpy's huge-page advice now (read by setting it back to what it was)."""
    fn = _memory._setter()
    prev = bool(fn(True))
    fn(prev)
    return prev


@pytest.mark.skipif(_memory._setter() is None, reason="numpy without the huge-page switch")
@pytest.mark.parametrize("before", [True, False])
def test_small_pages_turns_the_advice_off_and_back(before):
    fn = _memory._setter()
    old = bool(fn(before))
    try:
        with _memory.small_pages():
            assert _advice() is False
            # nested: still off inside, the outer setting after
            with _memory.small_pages():
                assert _advice() is False
            assert _advice() is False
        assert _advice() is before
        with pytest.raises(RuntimeError), _memory.small_pages():
            raise RuntimeError("the setting comes back after an error too")
        assert _advice() is before
    finally:
        fn(old)


def test_small_pages_change_no_result(monkeypatch):
    """The same mask and heights with and without it (a raised square of known relief)."""
    m = synthetic.raised_square(size=40.0, spacing=0.5, noise=0.02, seed=3)
    outs = []
    for on in (True, False):
        monkeypatch.setattr(_memory, "SMALL_PAGES", on)
        outs.append(relief.extract_relief(m, base_scale=6.0))
    a, b = outs
    truth = np.asarray(m.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    mask = np.asarray(a.point_data[N.RELIEF_MASK]).astype(bool)
    # the extraction itself works here (a 20 mm square, 1 mm high: most of it found)
    assert (mask & truth).sum() / (mask | truth).sum() > 0.8
    np.testing.assert_array_equal(mask, np.asarray(b.point_data[N.RELIEF_MASK]).astype(bool))
    # the same arithmetic on the same machine: heights equal to float64 rounding of 1 mm
    np.testing.assert_allclose(a.point_data[N.RELIEF_HEIGHT], b.point_data[N.RELIEF_HEIGHT],
                               rtol=0, atol=1e-12)
