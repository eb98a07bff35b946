"""The shortcuts of the SB10DD level scan (issue 12), each against the direct computation.

- closed-loop stability from the poles of the plant and of ``K`` when ``P22 = 0``
  (``det(zI - Acl) = det(zI - A) det(zI - Ak)``) against the eigenvalues of the full ``Acl``;
- the closed-form ``sigma_max`` of ``(m, 2)`` stacks against numpy's SVD;
- the one-thread BLAS limit of ``design_hinf`` (threadpoolctl's own report).
"""

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.linalg import sigma_max_two_columns as _sigma_max_two_columns
from mimoilc.core.systems import StateSpaceModel
from mimoilc.hinf import design as H
from mimoilc.hinf.plant import (
    closed_loop_stable,
    markov_delay,
    p22_vanishes,
    plant_variants,
    spectral_radius,
    weight_model,
)

TS = 1e-3


def _acl_radius(A, B, C, D, m1, nmeas, K):
    """Spectral radius of the closed-loop matrix, formed in full (the direct computation)."""
    Ak, Bk, Ck, Dk = K
    B2, C2 = B[:, m1:], C[C.shape[0] - nmeas:, :]
    Acl = np.block([[A + B2 @ Dk @ C2, B2 @ Ck], [Bk @ C2, Ak]])
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


@pytest.fixture(scope="module")
def two_block():
    """A 2x2 two-block generalised plant as the scan builds it (preview 2, 2nd-order q)."""
    rng = np.random.default_rng(4)
    n = 6
    A = np.diag(rng.uniform(-0.8, 0.8, n)) + 0.05 * rng.standard_normal((n, n))
    sp = StateSpaceModel(A, rng.standard_normal((n, 2)), rng.standard_normal((2, n)),
                         np.zeros((2, 2)), TS)
    d, sp1 = markov_delay(sp, 2)
    q = ZeroPhaseFilter.butterworth(2, 0.3, 2, TS)
    b = np.asarray(q.b, float)
    a = np.asarray(q.a, float)
    W = weight_model(b, a, 2, TS)
    V = weight_model(b * (-1.0) ** np.arange(b.size), a * (-1.0) ** np.arange(a.size), 2, TS)
    plants, lazy, m1 = plant_variants(sp1, 2 - d, W, V, 0.0)
    return plants["plain"], lazy, m1


def test_p22_structure_of_the_e11_plants(two_block):
    (A, B, C, D), lazy, m1 = two_block
    assert p22_vanishes(A, B[:, m1:], C[4:], D[4:, m1:])
    # and the transfer P22 really vanishes (dense solves at a few points)
    for z in np.exp(1j * np.array([0.1, 1.0, 3.0])):
        P22 = C[4:] @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B[:, m1:]) + D[4:, m1:]
        assert np.max(np.abs(P22)) == 0.0
    # a feedthrough or a coupling from u to y is detected
    D2 = D.copy()
    D2[4, m1] = 1e-300
    assert not p22_vanishes(A, B[:, m1:], C[4:], D2[4:, m1:])
    B2 = B.copy()
    B2[0, m1] = 1.0  # u now drives a state of SP1, which y reads
    assert not p22_vanishes(A, B2[:, m1:], C[4:], D[4:, m1:])


@pytest.mark.parametrize("seed", range(12))
def test_p22_structural_shortcut_against_the_products(seed):
    """Sparse random patterns (some coupled, some not, one with products that cancel to an
    exact zero): ``p22_vanishes`` says True exactly when every ``C2 A^k B2`` (k < n) is 0."""
    rng = np.random.default_rng(seed)
    n = 8
    A = rng.standard_normal((n, n)) * (rng.uniform(size=(n, n)) < 0.15)
    B2 = np.zeros((n, 1))
    B2[rng.integers(n), 0] = 1.0
    C2 = np.zeros((1, n))
    C2[0, rng.integers(n)] = 1.0
    if seed == 0:  # two paths whose products cancel exactly: coupled, but P22 = 0
        A = np.zeros((n, n))
        A[1, 0], A[2, 0], A[3, 1], A[3, 2] = 1.0, 1.0, 1.0, -1.0
        B2[:] = 0.0
        B2[0, 0] = 1.0
        C2[:] = 0.0
        C2[0, 3] = 1.0
    P, ref = B2, True
    for _ in range(n):
        ref = ref and not np.any(C2 @ P != 0.0)
        P = A @ P
    assert p22_vanishes(A, B2, C2, np.zeros((1, 1))) is ref
    assert not p22_vanishes(A, B2, C2, np.ones((1, 1)))


@pytest.mark.parametrize("radius", [0.5, 0.99, 1.0 - 1e-12, 1.05])
def test_closed_loop_stability_matches_the_full_matrix(two_block, radius):
    (A, B, C, D), _, m1 = two_block
    rng = np.random.default_rng(1)
    nk = 5
    Ak = rng.standard_normal((nk, nk))
    Ak *= radius / spectral_radius(Ak)
    K = (Ak, rng.standard_normal((nk, 2)), rng.standard_normal((2, nk)),
         rng.standard_normal((2, 2)))
    full = _acl_radius(A, B, C, D, m1, 2, K) < 1.0 - 1e-10
    assert closed_loop_stable(A, B, C, D, m1, 2, K) == full
    assert closed_loop_stable(A, B, C, D, m1, 2, K, True, spectral_radius(A)) == full
    assert full == (radius < 1.0 - 1e-10)  # the test's premise: the poles are those of A, Ak


def test_closed_loop_stability_without_the_structure_uses_acl(two_block):
    """With ``u`` coupled into ``y`` the shortcut does not apply; the verdict is that of
    ``Acl`` (here unstable although ``A`` and ``Ak`` are both stable)."""
    (A, B, C, D), _, m1 = two_block
    B2 = B.copy()
    B2[:, m1:] += 0.5  # u drives every state
    nk = 2
    K = (0.1 * np.eye(nk), np.ones((nk, 2)), np.ones((2, nk)), 40.0 * np.eye(2))
    assert not p22_vanishes(A, B2[:, m1:], C[4:], D[4:, m1:])
    full = _acl_radius(A, B2, C, D, m1, 2, K) < 1.0 - 1e-10
    assert closed_loop_stable(A, B2, C, D, m1, 2, K) == full
    assert spectral_radius(A) < 1 and spectral_radius(K[0]) < 1 and not full


@pytest.mark.parametrize("m", [1, 2, 4, 7])
def test_sigma_max_two_columns_against_svd(m):
    rng = np.random.default_rng(m)
    M = rng.standard_normal((200, m, 2)) + 1j * rng.standard_normal((200, m, 2))
    M[0] = 0.0
    M[1, :, 1] = 3.0 * M[1, :, 0]  # rank one
    M[2] *= 1e-150  # tiny, no underflow to a wrong value
    ref = np.linalg.svd(M, compute_uv=False)[:, 0]
    got = _sigma_max_two_columns(M)
    assert got[0] == 0.0
    assert np.max(np.abs(got[1:] - ref[1:]) / ref[1:]) <= 1e-14


def test_design_runs_on_one_blas_thread(monkeypatch):
    """Inside ``design_hinf`` every BLAS threadpoolctl finds runs one thread (the limit that
    keeps a loaded machine from oversubscribing); it is restored afterwards."""
    seen = []
    before = {i["filepath"]: i["num_threads"] for i in threadpool_info()}
    real = H._design_routes

    def spy(*a, **k):
        seen.extend(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
        return real(*a, **k)

    monkeypatch.setattr(H, "_design_routes", spy)
    sp = StateSpaceModel([[0.0]], [[1.0]], [[-1.5]], [[1.0]], TS)
    d = H.design_hinf(sp, 2)
    assert seen and set(seen) == {1}
    assert {i["filepath"]: i["num_threads"] for i in threadpool_info()} == before
    assert abs(d.gamma - 1.5 ** -2) <= 1e-5


def test_verification_reuses_the_screened_points_exactly():
    """``_reuse_response``: the screening's values where the point is one of its points, the
    Schur route elsewhere; every value equal to the direct computation (dense solves)."""
    from conftest import direct_freqresp

    from mimoilc.hinf.two_block import _reuse_response
    from mimoilc.hinf.verify import accurate_response, schur_data

    rng = np.random.default_rng(7)
    n = 9
    A = rng.standard_normal((n, n))
    A *= 0.97 / np.max(np.abs(np.linalg.eigvals(A)))
    k = StateSpaceModel(A, rng.standard_normal((n, 2)), rng.standard_normal((2, n)),
                        rng.standard_normal((2, 2)), TS)
    schur = schur_data(k)
    ws = rng.permutation(rng.uniform(0.0, np.pi, 40))  # unsorted, as the screening's
    screened = (ws, accurate_response(k, ws, schur))
    w = np.r_[ws[5:25], rng.uniform(0.0, np.pi, 30)]
    got = _reuse_response(k, w, schur, screened)
    ref = direct_freqresp(k.A, k.B, k.C, k.D, w)
    assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref))
    # the shared points are the screening's values, bit for bit
    assert np.array_equal(got[:20], screened[1][5:25])
    # a marker in the screened values shows they are taken, not recomputed
    marked = (ws, screened[1] + 1.0)
    assert np.array_equal(_reuse_response(k, w, schur, marked)[:20], screened[1][5:25] + 1.0)
    assert np.array_equal(_reuse_response(k, w[20:], schur, marked), got[20:])
    assert np.array_equal(_reuse_response(k, w, schur, None), accurate_response(k, w, schur))
