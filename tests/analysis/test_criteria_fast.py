"""The fast route of E3/E8 (``analysis.loopdata.loop_entries`` + ``core.linalg.
loop_sigma_entries``) against an independent computation: dense solves per frequency for
``SP`` and ``Lbar``, ``numpy.exp`` for the preview, ``scipy.signal.sosfreqz`` for ``Q`` and
``numpy.linalg.svd`` per frequency. Relative tolerance 1e-9 of the curve's maximum."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from conftest import direct_freqresp, random_stable_model

from mimoilc import FRF, PreviewFilter, StateSpaceModel, ZeroPhaseFilter, e3, e8
from mimoilc.analysis.loopdata import loop_entries

W = np.linspace(0.0, np.pi, 1201)


def _reference(sp, L, Q, w):
    G = direct_freqresp(sp.A, sp.B, sp.C, sp.D, w)
    lb = L.lbar
    Lw = np.exp(1j * w * L.preview)[:, None, None] * direct_freqresp(lb.A, lb.B, lb.C, lb.D, w)
    X = np.eye(G.shape[2]) - Lw @ G
    s = np.linalg.svd(X, compute_uv=False)[:, 0]
    if Q is not None:
        s = s * np.abs(scipy.signal.sosfreqz(Q.sos, w)[1]) ** 2
    return s


@pytest.mark.parametrize("p, q, preview", [(2, 2, 0), (2, 2, 3), (2, 2, 12), (3, 2, 1),
                                           (3, 3, 2), (1, 1, 5)])
@pytest.mark.parametrize("with_q", [False, True])
def test_e3_fast_route_matches_direct_solves_and_svd(rng, p, q, preview, with_q):
    sp = random_stable_model(rng, 8, p, q, radius=0.97)
    L = PreviewFilter(random_stable_model(rng, 5, q, p, radius=0.8), preview)
    Q = ZeroPhaseFilter.butterworth(3, 0.3, q, 1e-3) if with_q else None
    assert loop_entries(sp, L, Q, W) is not None  # the fast route applies
    ref = _reference(sp, L, Q, W)
    got = e3(sp, L, Q, W)
    assert got.evaluated_on == "model"
    assert np.abs(got.values - ref).max() <= 1e-9 * ref.max()
    assert got.worst_w == W[int(np.argmax(ref))]


def test_e8_fast_route_is_q_times_the_loop(rng):
    sp = random_stable_model(rng, 6, 2, 2, radius=0.95)
    L = PreviewFilter(random_stable_model(rng, 4, 2, 2, radius=0.7), 2)
    Q = ZeroPhaseFilter.butterworth(2, 0.5, 2, 1e-3)
    ref = _reference(sp, L, Q, W)
    assert np.abs(e8(sp, L, Q, W).values - ref).max() <= 1e-9 * ref.max()


def test_other_inputs_take_the_general_route(rng):
    """An FRF, a matrix Q and an L with a pole at z = 1 are not for the fast route; the
    results agree with it where both apply."""
    sp = random_stable_model(rng, 6, 2, 2, radius=0.95)
    L = PreviewFilter(random_stable_model(rng, 4, 2, 2, radius=0.7), 1)
    frf = FRF(W, sp.freqresp(W), sp.Ts)
    assert loop_entries(frf, L, None, W) is None
    np.testing.assert_allclose(e3(frf, L, None, W).values, e3(sp, L, None, W).values,
                               rtol=1e-10)
    integ = StateSpaceModel.from_zpk([], [1.0], 1.0, sp.Ts).append(
        StateSpaceModel.from_zpk([], [1.0], 1.0, sp.Ts))
    Li = PreviewFilter(integ @ L.lbar, 1)
    assert loop_entries(sp, Li, None, W) is None  # infinite at w = 0: the limit route
    assert np.isfinite(e3(sp, Li, None, W).values).all()


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("with_q", [False, True])
def test_e6_e7_fast_route_match_direct_solves_and_svd(rng, p, with_q):
    """E6 (``I - L diag(SP)``) and E7 (the multi-loop form of E3) on the fast route against
    dense solves and per-frequency SVD; E7 equals E3."""
    from mimoilc import e6, e7

    sp = random_stable_model(rng, 8, p, p, radius=0.97)
    L = PreviewFilter(random_stable_model(rng, 5, p, p, radius=0.8), 2)
    Q = ZeroPhaseFilter.butterworth(3, 0.3, p, 1e-3) if with_q else None
    G = direct_freqresp(sp.A, sp.B, sp.C, sp.D, W)
    lb = L.lbar
    Lw = np.exp(2j * W)[:, None, None] * direct_freqresp(lb.A, lb.B, lb.C, lb.D, W)
    q = 1.0 if Q is None else np.abs(scipy.signal.sosfreqz(Q.sos, W)[1]) ** 2
    Gd = np.einsum("fii->fi", G)[:, :, None] * np.eye(p)
    ref6 = q * np.linalg.svd(np.eye(p) - Lw @ Gd, compute_uv=False)[:, 0]
    got6 = e6(sp, L, Q, W)
    assert np.abs(got6.values - ref6).max() <= 1e-9 * ref6.max()
    ref3 = _reference(sp, L, Q, W)
    assert np.abs(e7(sp, L, Q, W).values - ref3).max() <= 1e-9 * ref3.max()
