"""Fast paths of the frequency-domain linear algebra against direct computations.

``sigma_max`` of 2x2 and 3x3 blocks (closed forms) against ``numpy.linalg.svd``; the Schur-form
evaluation (defective ``A``: delay chains, repeated poles) against one dense solve per frequency
(``direct_freqresp`` in conftest).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import direct_freqresp, random_stable_model

from mimoilc import StateSpaceModel
from mimoilc.core.evaluate import evaluate_schur
from mimoilc.core.linalg import sigma_max


@pytest.mark.parametrize("scale", [1e-150, 1e-8, 1.0, 1e8, 1e150])
def test_sigma_max_2x2_closed_form_matches_svd(rng, scale):
    X = scale * (rng.standard_normal((2000, 2, 2)) + 1j * rng.standard_normal((2000, 2, 2)))
    ref = np.linalg.svd(X, compute_uv=False)[:, 0]
    assert np.allclose(sigma_max(X), ref, rtol=1e-13, atol=0)


def test_sigma_max_2x2_rank_deficient_and_structured(rng):
    u = rng.standard_normal((500, 2, 1)) + 1j * rng.standard_normal((500, 2, 1))
    v = rng.standard_normal((500, 1, 2)) + 1j * rng.standard_normal((500, 1, 2))
    rank1 = u @ v
    diag = np.zeros((3, 2, 2), dtype=complex)
    diag[:, 0, 0] = [1.0, 0.0, 3.0]
    diag[:, 1, 1] = [1.0, 0.0, -5.0j]
    X = np.concatenate([rank1, diag, np.eye(2)[None] * (1 - 1e-16)])
    ref = np.linalg.svd(X, compute_uv=False)[:, 0]
    assert np.allclose(sigma_max(X), ref, rtol=1e-13, atol=1e-300)
    assert sigma_max(diag)[1] == 0.0


def test_sigma_max_other_shapes_unchanged(rng):
    X = rng.standard_normal((50, 3, 2)) + 1j * rng.standard_normal((50, 3, 2))
    assert np.allclose(sigma_max(X), np.linalg.svd(X, compute_uv=False)[:, 0], rtol=1e-14)


def _with_singular_values(rng, sv):
    """``U diag(sv) V`` with random unitary ``U, V`` per row of ``sv`` (shape (n, 3))."""
    def unitary():
        g = rng.standard_normal((sv.shape[0], 3, 3)) + 1j * rng.standard_normal((sv.shape[0], 3, 3))
        return np.linalg.qr(g)[0]
    return unitary() @ (sv[:, :, None] * np.eye(3)) @ unitary()


@pytest.mark.parametrize("case", ["random", "ill-conditioned", "rank 1", "rank 2",
                                  "equal top two", "close top two", "all close",
                                  "near identity", "huge", "tiny"])
def test_sigma_max_3x3_closed_form_matches_svd(rng, case):
    """The trigonometric closed form (with its SVD fallback where ``arccos`` loses digits)
    against ``numpy.linalg.svd``: relative 1e-12 on every row."""
    n = 3000
    one, u = np.ones(n), rng.uniform(0.0, 1.0, n)
    cplx = rng.standard_normal((n, 3, 3)) + 1j * rng.standard_normal((n, 3, 3))
    X = {
        "random": lambda: cplx,
        "ill-conditioned": lambda: _with_singular_values(
            rng, np.c_[one, 10.0 ** rng.uniform(-12, 0, n), 10.0 ** rng.uniform(-16, -8, n)]),
        "rank 1": lambda: _with_singular_values(rng, np.c_[one, 0 * one, 0 * one]),
        "rank 2": lambda: _with_singular_values(rng, np.c_[one, u, 0 * one]),
        "equal top two": lambda: _with_singular_values(rng, np.c_[one, one, u]),
        "close top two": lambda: _with_singular_values(
            rng, np.c_[one, 1 - 10.0 ** rng.uniform(-14, -2, n), u]),
        "all close": lambda: _with_singular_values(
            rng, np.c_[one, 1 - 10.0 ** rng.uniform(-15, -3, n),
                       1 - 10.0 ** rng.uniform(-15, -3, n)]),
        "near identity": lambda: np.eye(3) - 10.0 ** rng.uniform(-10, -1, (n, 1, 1)) * cplx,
        "huge": lambda: 1e150 * cplx,
        "tiny": lambda: 1e-160 * cplx,
    }[case]()
    ref = np.linalg.svd(X, compute_uv=False)[:, 0]
    np.testing.assert_allclose(sigma_max(X), ref, rtol=1e-12, atol=0)


def test_sigma_max_3x3_zero_and_non_finite_rows():
    X = np.zeros((3, 3, 3), dtype=complex)
    X[1] = np.diag([2.0, -7.0j, 1.0])
    X[2, 0, 0] = np.nan
    out = sigma_max(X)
    assert out[0] == 0.0 and out[1] == pytest.approx(7.0, rel=1e-15) and np.isnan(out[2])


def test_schur_evaluation_defective_matches_direct_solve(rng):
    """Delay chain (Jordan block at 0) in series with a random model: the Schur route."""
    g = random_stable_model(rng, 8, 2, 2, radius=0.9)
    m = StateSpaceModel.delay(5, 2, 1e-3) @ g
    # (freqresp takes the block-modal route here; the Schur route is called directly)
    w = np.r_[0.0, np.geomspace(1e-4, np.pi, 301)]
    ref = direct_freqresp(m.A, m.B, m.C, m.D, w)
    out = evaluate_schur(*m._schur, m.D, np.exp(1j * w))
    assert np.abs(out - ref).max() <= 1e-11 * np.abs(ref).max()
    assert np.abs(m.freqresp(w) - ref).max() <= 1e-11 * np.abs(ref).max()


@pytest.mark.parametrize("scale", [1e-120, 1.0, 1e120])
@pytest.mark.parametrize("with_q", [False, True])
def test_loop_sigma_max_matches_svd_of_the_product(rng, scale, with_q):
    def c(*shape):
        return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)

    n = 3000
    L, G = c(n, 2, 2), c(n, 2, 2)
    Q = c(n, 2, 2) * scale if with_q else None
    X = np.eye(2) - L @ G
    if with_q:
        X = Q @ X
    ref = np.linalg.svd(X, compute_uv=False)[:, 0]
    from mimoilc.core.linalg import loop_sigma_max

    assert np.allclose(loop_sigma_max(Q, L, G), ref, rtol=1e-12, atol=0)


def test_loop_sigma_max_other_shapes(rng):
    from mimoilc.core.linalg import loop_sigma_max

    L = rng.standard_normal((40, 3, 2)) + 0j
    G = rng.standard_normal((40, 2, 3)) + 0j
    Q = rng.standard_normal((40, 3, 3)) + 0j
    ref = np.linalg.svd(Q @ (np.eye(3) - L @ G), compute_uv=False)[:, 0]
    assert np.allclose(loop_sigma_max(Q, L, G), ref, rtol=1e-13)
