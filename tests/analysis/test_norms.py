"""Tests of the verified L-infinity norm (mimoilc.norms)."""

import numpy as np
import pytest

from mimoilc.analysis.norms import hamiltonian_check, linf_norm
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.linalg import enriched_grid as default_grid
from mimoilc.core.linalg import sigma_max
from mimoilc.core.systems import StateSpaceModel

TS = 1e-3


def _resonance(r, theta):
    """G(z) = (1 - r)^2 / ((z - r e^{j theta})(z - r e^{-j theta})) as a real 2-state model."""
    a1, a2 = -2 * r * np.cos(theta), r ** 2
    A = np.array([[-a1, -a2], [1.0, 0.0]])
    return StateSpaceModel(A, [[1.0], [0.0]], [[0.0, (1 - r) ** 2]], [[0.0]], TS)


def test_first_order_closed_form():
    """|1/(z - a)| peaks at w = 0 with value 1/(1 - a) for 0 < a < 1 (and at pi for a < 0)."""
    for a in (0.9, -0.7):
        g = StateSpaceModel([[a]], [[1.0]], [[1.0]], [[0.0]], TS)
        res = linf_norm(g)
        assert res.norm == pytest.approx(1.0 / (1.0 - abs(a)), rel=1e-12)
        assert res.worst_w == pytest.approx(0.0 if a > 0 else np.pi, abs=1e-9)


def test_sharp_resonance_against_closed_form():
    """Peak of a lightly damped pair: |G| = (1-r)^2 / (|e^jw - p| |e^jw - conj p|), maximised on
    a very fine independent grid around theta (brute force reference)."""
    r, theta = 0.9995, 1.234567
    g = _resonance(r, theta)
    ww = theta + np.linspace(-5e-3, 5e-3, 400001)
    z = np.exp(1j * ww)
    ref = np.max((1 - r) ** 2 / np.abs((z - r * np.exp(1j * theta)) * (z - r * np.exp(-1j * theta))))
    res = linf_norm(g, n_grid=300)  # coarse uniform grid: the pole-enriched points must find it
    assert res.norm == pytest.approx(ref, rel=1e-9)
    assert res.norm >= ref * (1 - 1e-12)


def test_unstable_and_noncausal_systems():
    """L-infinity (not H-infinity): |1/(z - 2)| peaks at w = 0 with 1; a preview z^3 has |.| = 1."""
    g = StateSpaceModel([[2.0]], [[1.0]], [[1.0]], [[0.0]], TS)
    assert linf_norm(g).norm == pytest.approx(1.0, rel=1e-12)
    f = PreviewFilter(StateSpaceModel.gain(np.array([[0.5]]), TS), 3)
    assert linf_norm(f).norm == pytest.approx(0.5, rel=1e-12)


def test_mimo_static_and_callable():
    M = np.array([[1.0, 2.0], [0.0, 3.0]])
    s = np.linalg.svd(M, compute_uv=False)[0]
    res = linf_norm(lambda w: np.broadcast_to(M + 0j, (w.size, 2, 2)))
    assert res.norm == pytest.approx(s, rel=1e-14)
    norm, w = res  # unpacks as a pair
    assert norm == res.norm and 0 <= w <= np.pi


def test_sigma_max_matches_svd():
    rng = np.random.default_rng(0)
    G = rng.standard_normal((5, 3, 2)) + 1j * rng.standard_normal((5, 3, 2))
    ref = [np.linalg.svd(g, compute_uv=False)[0] for g in G]
    np.testing.assert_allclose(sigma_max(G), ref, rtol=1e-13)
    np.testing.assert_allclose(sigma_max(G[:, :, :1]), np.linalg.norm(G[:, :, 0], axis=1))


def test_hamiltonian_certificate_brackets_norm():
    """The grid-free certificate agrees with the refined grid value on both sides."""
    import control
    from conftest import direct_freqresp

    rng = np.random.default_rng(1)
    np.random.seed(7)  # control.drss draws from numpy's global generator
    s = control.drss(6, 2, 2)
    g = StateSpaceModel(0.97 * s.A, s.B, s.C, s.D + 0.1 * rng.standard_normal((2, 2)), TS)
    n = linf_norm(g).norm
    assert hamiltonian_check(g, n * (1 + 1e-6))
    assert not hamiltonian_check(g, n * (1 - 1e-6))
    # and a dense-grid lower bound from one solve per frequency (never above the norm)
    w = np.linspace(0.0, np.pi, 20001)
    dense = np.max(np.linalg.svd(direct_freqresp(g.A, g.B, g.C, g.D, w), compute_uv=False))
    assert dense <= n * (1 + 1e-9)
    assert dense >= n * (1 - 1e-3)


def test_default_grid_enriched_near_poles():
    w = default_grid(100, np.array([0.999 * np.exp(0.5j)]))
    assert np.any(np.abs(w - 0.5) < 1e-3 / 10)
    assert w[0] == 0.0 and w[-1] == np.pi and np.all(np.diff(w) > 0)
