"""Lifted matrices and ``run_trials`` against a reference independent of ``simulate()``.

``lifted_model`` builds its Toeplitz matrix from ``markov()``, which calls ``simulate()``; the
reference here builds the same matrices from powers of ``A`` (``h[0] = D``, ``h[k] = C A^(k-1)
B``) and, for the zero-phase ``Q``, from the impulse response of the difference equation
``sum_i a_i y[k-i] = sum_i b_i x[k-i]`` by a plain loop, with the Toeplitz entries placed one
by one. ``run_trials`` is then checked against the E2 iteration written with these matrices.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_stable_model

from mimoilc import (
    IlcProblem,
    PreviewFilter,
    ZeroPhaseFilter,
    lifted_model,
    lifted_operator,
    lifted_preview,
    lifted_zero_phase,
    run_trials,
)


def markov_from_powers(m, N):
    """``h[0] = D``, ``h[k] = C A^(k-1) B`` by repeated multiplication with ``A``."""
    h = np.empty((N, m.n_outputs, m.n_inputs))
    h[0] = m.D
    AkB = np.asarray(m.B, dtype=float)
    for k in range(1, N):
        h[k] = m.C @ AkB
        AkB = m.A @ AkB
    return h


def toeplitz_loops(h):
    """``M[k p + i, l q + j] = h[k - l, i, j]`` for ``k >= l``, entry by entry."""
    N, p, q = h.shape
    M = np.zeros((N * p, N * q))
    for k in range(N):
        for l in range(k + 1):
            M[k * p:(k + 1) * p, l * q:(l + 1) * q] = h[k - l]
    return M


def difference_equation_impulse(b, a, N):
    """Impulse response of ``b(z^-1) / a(z^-1)`` by the recursion, sample by sample."""
    b = np.asarray(b, float) / a[0]
    a = np.asarray(a, float) / a[0]
    x = np.zeros(N)
    x[0] = 1.0
    y = np.zeros(N)
    for k in range(N):
        acc = sum(b[i] * x[k - i] for i in range(len(b)) if k - i >= 0)
        acc -= sum(a[i] * y[k - i] for i in range(1, len(a)) if k - i >= 0)
        y[k] = acc
    return y


def ref_model(m, N):
    return toeplitz_loops(markov_from_powers(m, N))


def ref_preview(L, N):
    """Rows shifted up by the preview (``z^p``), the last ``p`` output samples zero."""
    M = ref_model(L.lbar, N)
    c = L.lbar.n_outputs
    out = np.zeros_like(M)
    for k in range(N - L.preview):
        out[k * c:(k + 1) * c] = M[(k + L.preview) * c:(k + L.preview + 1) * c]
    return out


def ref_zero_phase(Q, N):
    h = difference_equation_impulse(Q.b, Q.a, N)
    T = toeplitz_loops(h[:, None, None])
    QN = T @ T.T if Q.passes == "backward-forward" else T.T @ T
    return np.kron(QN, np.eye(Q.n_channels))


@pytest.fixture
def setup(rng):
    sp = random_stable_model(rng, 6, 2, 2, Ts=1e-3, radius=0.9)
    lbar = random_stable_model(rng, 4, 2, 2, Ts=1e-3, radius=0.8)
    # scale L so that the iteration neither explodes nor is trivially zero
    L = PreviewFilter(lbar.scaled(0.3), preview=3)
    return sp, L


def test_lifted_model_equals_powers_of_a(rng):
    m = random_stable_model(rng, 9, 2, 3, Ts=1e-3)
    np.testing.assert_allclose(lifted_model(m, 25), ref_model(m, 25), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("preview", [0, 1, 4, 30])
def test_lifted_preview_is_a_shift_of_powers_of_a(rng, preview):
    lbar = random_stable_model(rng, 5, 2, 2, Ts=1e-3)
    L = PreviewFilter(lbar, preview)
    N = 20
    np.testing.assert_allclose(lifted_preview(L, N), ref_preview(L, N), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("passes", ["forward-backward", "backward-forward"])
@pytest.mark.parametrize("squared", [False, True])
def test_lifted_zero_phase_from_the_difference_equation(passes, squared):
    Q = ZeroPhaseFilter.butterworth(2, 0.3 * np.pi, 2, 1e-3, passes, squared=squared)
    N = 40
    np.testing.assert_allclose(lifted_zero_phase(Q, N), ref_zero_phase(Q, N),
                               rtol=1e-9, atol=1e-12)


def test_lifted_operator_equals_the_reference_product(setup):
    sp, L = setup
    Q = ZeroPhaseFilter.butterworth(2, 0.4 * np.pi, 2, 1e-3)
    N = 30
    ref = ref_zero_phase(Q, N) @ (np.eye(2 * N) - ref_preview(L, N) @ ref_model(sp, N))
    np.testing.assert_allclose(lifted_operator(sp, L, Q, N), ref, rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("passes", ["forward-backward", "backward-forward"])
def test_run_trials_equals_the_lifted_iteration(setup, rng, passes):
    sp, L = setup
    s = random_stable_model(rng, 3, 2, 2, Ts=1e-3, radius=0.7)
    Q = ZeroPhaseFilter.butterworth(2, 0.35 * np.pi, 2, 1e-3, passes)
    N, n_trials = 40, 6
    r = rng.standard_normal((N, 2))
    hist = run_trials(IlcProblem(sp, r, s), L, Q, n_trials)
    SPn, Ln, Qn, Sn = ref_model(sp, N), ref_preview(L, N), ref_zero_phase(Q, N), ref_model(s, N)
    e0 = Sn @ r.ravel()
    f = np.zeros(2 * N)
    for j in range(n_trials + 1):
        e = e0 - SPn @ f
        np.testing.assert_allclose(hist.errors[j].ravel(), e, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(hist.feedforwards[j].ravel(), f, rtol=1e-8, atol=1e-10)
        assert hist.error_norm[j] == pytest.approx(np.linalg.norm(e.reshape(N, 2), 2), rel=1e-9)
        f = Qn @ (f + Ln @ e)
    # the run learned something (the check is not on a trivial iteration)
    assert hist.error_norm[-1] != pytest.approx(hist.error_norm[0], rel=1e-3)
