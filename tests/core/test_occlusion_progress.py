"""Progress of the occlusion methods: at least 20 steps, results independent of them."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis.occlusion import ambient_occlusion


@pytest.mark.parametrize("method", ["vo", "ao_sphere"])
def test_progress_has_at_least_20_steps_and_the_result_does_not_depend_on_them(method):
    from stelaevis.occlusion import ambient as A

    mesh = synthetic.dimple(R=5.0, size=30.0, spacing=0.25)     # 14 641 vertices
    seen = []
    out = ambient_occlusion(mesh, method=method, radius=3.0, samples=8,
                            progress=lambda f, m: seen.append(f) or True)
    fractions = sorted(set(np.round(seen, 6)))
    assert len(fractions) >= 20, fractions
    # the same samples with the old chunking (RAY_BUDGET only): the values are identical
    old = A.MIN_CHUNKS
    try:
        A.MIN_CHUNKS = 1
        ref = ambient_occlusion(mesh, method=method, radius=3.0, samples=8)
    finally:
        A.MIN_CHUNKS = old
    np.testing.assert_allclose(out.point_data[method], ref.point_data[method], rtol=1e-12,
                               atol=1e-12)
