"""VO on the sample stela: carvings revealed (W1), open scan = closed solid away from borders."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import samples
from stelaevis._core import meshutil
from stelaevis._core import names as N
from stelaevis.evaluate import wasserstein
from stelaevis.occlusion import ambient as O


@pytest.fixture(scope="module")
def stelae():
    return samples.load("stela_closed"), samples.load("stela_open")


@pytest.fixture(scope="module")
def open_vo(stelae):
    return O.ambient_occlusion(stelae[1], method="vo", radius=10.0, samples=16)


@pytest.mark.slow
def test_open_stela_carvings_dark(stelae, open_vo):
    _, op = stelae
    ok = open_vo.point_data[N.OPEN_BORDER] == 0
    carved = op.point_data[N.CARVED_MASK].astype(bool)
    assert 0 < ok.mean() < 1 and (ok & carved).sum() > 1000
    w1 = wasserstein(open_vo.point_data[N.VO], carved, reliable=ok)
    assert w1 > 1.2            # measured 1.94 at 16 samples; the paper's VO: best of six
    g = open_vo.point_data[N.GREY]
    assert g[ok & carved].mean() < g[ok & ~carved].mean() - 60


@pytest.mark.slow
def test_open_stela_matches_closed(stelae, open_vo):
    closed, op = stelae
    ci = op.point_data["closed_index"]
    V, F = meshutil.triangles(op)
    r = 10.0
    # best-fit planes reach ~r/4 beyond r (aggregation cells), so compare from 1.25 r
    far = np.flatnonzero(meshutil.distance_to_boundary(V, F) > 1.25 * r)[::4]
    Vc, Fc = meshutil.triangles(closed)
    vo_c = O.volumetric_obscurance(Vc, Fc, r, 16, vertices=ci[far])["vo"]
    vo_o = open_vo.point_data[N.VO][far]
    assert np.max(np.abs(vo_o - vo_c) / vo_c) < 0.02
    carved = op.point_data[N.CARVED_MASK][far].astype(bool)
    assert wasserstein(vo_c, carved) > 1.2
