"""Tests of the ZMETC learning filters (SISO and MIMO): L = psi G^-1 with the all-pass
psi = B_u / rev(B_u), so L G = psi I, |psi| = 1, psi(1) = 1 and sigma_max(I - L G) <= 2."""

import control
import numpy as np
import pytest
from conftest import minphase_model

from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import (
    ContinuousTimeError,
    DesignError,
    ImproperSystemError,
    NotSquareError,
    OptionError,
    ShapeError,
    UnstableSystemError,
)
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.zmetc import allpass_response, design_mimo_zmetc, design_zmetc
from mimoilc.inversion.zpetc import design_zpetc
from mimoilc.studies.example7.model import K1, K2, example7_plant

W = np.linspace(0.0, np.pi, 2001)
Z = control.tf([1, 0], [1], 1.0)


def _psi(zeros, w=W):
    """All-pass prod (z - u) / (1 - u z), computed here from the zeros (independent of zmetc)."""
    z = np.exp(1j * np.asarray(w))[:, None]
    u = np.asarray(zeros, dtype=complex)[None, :]
    return np.prod((z - u) / (1.0 - u * z), axis=1)


def _example7_unstable_zero():
    # det G = (G11 - G12)(G11 + G12): zeros of k1 (z - .73)^2 -+ k2 (z - .97)^2
    r = np.r_[np.roots(K1 * np.poly([0.73, 0.73]) - K2 * np.poly([0.97, 0.97])),
              np.roots(K1 * np.poly([0.73, 0.73]) + K2 * np.poly([0.97, 0.97]))]
    return r[np.abs(r) > 1]


def _check_allpass_mimo(d, zeros, tol):
    p = d.model.n_outputs
    psi = _psi(zeros)
    assert np.max(np.abs(np.abs(psi) - 1.0)) < 1e-12
    X = d.lg(W)
    assert np.max(np.abs(X - psi[:, None, None] * np.eye(p))) < tol          # L G = psi I
    sv = np.linalg.svd(X, compute_uv=False)
    assert np.max(np.abs(sv - 1.0)) < tol                                     # |L G| = 1
    assert np.max(np.abs(d.lg([0.0])[0] - np.eye(p))) < tol                  # psi(1) = 1
    e = d.lg_error(W)
    assert np.max(e) <= 2.0 + tol                                             # no amplification
    np.testing.assert_allclose(e, np.abs(1.0 - psi), atol=tol)
    np.testing.assert_allclose(d.designed_lg_error(W), np.abs(1.0 - psi), atol=1e-9)
    assert d.stable and d.filter.is_stable() and d.filter.lbar.spectral_radius() < 1.0


# ------------------------------------------------------------------ SISO
def test_allpass_response_helper():
    np.testing.assert_allclose(allpass_response([1.5, -2 + 1j, -2 - 1j], W),
                               _psi([1.5, -2 + 1j, -2 - 1j]), rtol=1e-13)
    np.testing.assert_allclose(allpass_response([], W), 1.0)


@pytest.mark.parametrize("zeros", [[1.5, 0.5], [-1.3, 0.4, 1.2 + 0.8j, 1.2 - 0.8j], [2.5, -3.0]])
def test_siso_allpass(zeros):
    zeros = np.asarray(zeros, dtype=complex)
    n = zeros.size + 2
    poles = np.r_[0.8, 0.3, -0.2, 0.0, 0.6, 0.1][:n]
    g = StateSpaceModel.from_zpk(zeros, poles, 0.2, 1.0)
    d = design_zmetc(g)
    zu = zeros[np.abs(zeros) > 1]
    psi = _psi(zu)
    lg = d.lg(W)
    np.testing.assert_allclose(lg, psi, atol=1e-9)
    np.testing.assert_allclose(d.allpass(W), psi, atol=1e-12)
    assert np.max(np.abs(np.abs(lg) - 1)) < 1e-9 and abs(lg[0] - 1) < 1e-9
    assert np.max(d.lg_error(W)) <= 2 + 1e-9
    assert d.stable and d.filter.is_stable()
    # preview d (ZPETC's d + m less the m of the causal all-pass)
    assert d.preview == design_zpetc(g).preview - zu.size == n - zeros.size


def test_siso_minimum_phase_equals_zpetc():
    g = as_model(0.2 * (Z - 0.5) * (Z + 0.3) / ((Z - 0.8) * (Z - 0.3) * (Z + 0.2) * Z))
    d, ref = design_zmetc(g), design_zpetc(g)
    np.testing.assert_allclose(d.filter.freqresp(W), ref.filter.freqresp(W), rtol=1e-9, atol=1e-12)
    assert d.preview == ref.preview == 2
    np.testing.assert_allclose(d.lg(W), 1.0, atol=1e-10)


def test_mimo_on_siso_equals_siso():
    g = as_model(0.2 * (Z - 1.5) * (Z - 0.5) / ((Z - 0.8) * (Z - 0.3) * (Z + 0.2) * Z))
    a, b = design_mimo_zmetc(g), design_zmetc(g)
    np.testing.assert_allclose(a.filter.freqresp(W), b.filter.freqresp(W), rtol=1e-8, atol=1e-10)
    assert a.preview == b.preview == 2
    np.testing.assert_allclose(a.allpass_zeros, [1.5], rtol=1e-12)


def test_siso_refuses_bad_input():
    with pytest.raises(ShapeError):
        design_zmetc(example7_plant())
    with pytest.raises(UnstableSystemError):
        design_zmetc(StateSpaceModel.from_zpk([1.5], [1.1, 0.2], 1.0, 1.0))
    with pytest.raises(ContinuousTimeError):
        design_zmetc(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
    with pytest.raises(DesignError, match="unit circle"):
        design_zmetc(StateSpaceModel.from_zpk([-1.0], [0.5, 0.0], 1.0, 1.0))


# ------------------------------------------------------------------ MIMO, minimum phase
@pytest.mark.parametrize("n,p,seed", [(12, 2, 0), (9, 3, 1)])
def test_mimo_minimum_phase_is_inverse(n, p, seed):
    g = minphase_model(n, p, seed)
    d, ref = design_mimo_zmetc(g), design_mimo_zpetc(g)
    assert d.unstable_zeros.size == 0 and d.allpass_zeros.size == 0
    assert np.max(d.lg_error(W)) <= 1e-8
    assert d.preview == ref.preview
    Ld, Lr = d.filter.freqresp(W), ref.filter.freqresp(W)
    assert np.max(np.abs(Ld - Lr)) <= 1e-8 * np.max(np.abs(Lr))
    assert d.stable and d.smith_exact


# ------------------------------------------------------------------ MIMO, non-minimum phase
def test_example7_allpass():
    g = example7_plant()
    d = design_mimo_zmetc(g)
    u = _example7_unstable_zero()
    assert u.size == 1 and abs(u[0] - 1.1025) < 1e-3
    np.testing.assert_allclose(d.allpass_zeros, u, rtol=1e-10)
    _check_allpass_mimo(d, u, 1e-9)
    # poles of Lbar: the stable zeros of G, the mirrored 1/u and 0
    assert np.min(np.abs(d.filter.lbar.poles() - 1.0 / u[0].real)) < 1e-8
    # preview: one less than the common ZPETC's (psi is causal, phi_r is not)
    zp = design_mimo_zpetc(g)
    assert d.preview == zp.preview - 1 == 1
    # no high-frequency amplification (ZPETC: |1 - phi| ~ 420 at Nyquist)
    assert zp.lg_error([np.pi])[0] > 400 and d.lg_error([np.pi])[0] == pytest.approx(2, abs=1e-9)


def test_repeated_zero_diagonal_plant():
    # diag(g1, g2), both with a zero at 1.5. In exact arithmetic eps_1 = z - 1.5 and psi would
    # carry it once; the Smith form is taken on the *float* coefficients of N_R, where the two
    # factors differ by rounding, so it is generic (eps_1 = 1) and psi carries the zero twice.
    # Either way L G = psi I with psi the all-pass of the last invariant factor.
    g1 = StateSpaceModel.from_zpk([1.5], [0.5, 0.0], 0.3, 1.0)
    g2 = StateSpaceModel.from_zpk([1.5, 0.2], [0.6, 0.3, 0.0], 1.0, 1.0)
    d = design_mimo_zmetc(g1.append(g2))
    np.testing.assert_allclose(d.unstable_zeros, [1.5, 1.5], rtol=1e-7)
    assert d.allpass_zeros.size in (1, 2)
    np.testing.assert_allclose(d.allpass_zeros, 1.5, rtol=1e-7)
    _check_allpass_mimo(d, d.allpass_zeros, 1e-9)
    _check_allpass_mimo(d, [1.5] * d.allpass_zeros.size, 1e-6)


@pytest.mark.parametrize("n,p,seed", [(8, 2, 0), (10, 2, 1), (9, 3, 2)])
def test_random_nonminimum_phase(n, p, seed):
    np.random.seed(seed)
    while True:
        s = control.drss(n, p, p)
        s.dt = 1.0
        g = as_model(s)
        zz = g.zeros()
        if (g.minimal().n_states == n and np.sum(np.abs(zz) > 1) >= 2
                and np.all(np.abs(np.abs(zz) - 1) > 0.05) and np.all(np.abs(zz) < 20)):
            break
    d = design_mimo_zmetc(g)
    u = zz[np.abs(zz) > 1]   # AB08ND, independent of the Smith form
    _check_allpass_mimo(d, u, 1e-9)


def test_printer_sp_hat_allpass():
    from mimoilc.studies.printer.study import printer_setup

    g = printer_setup().sp_model
    d = design_mimo_zmetc(g)
    zz = g.zeros()
    u = zz[np.abs(zz) > 1]
    assert u.size == 2 and np.all(np.abs(u + 1.44) < 0.01)
    # MFD/rounding-limited accuracy on this lightly damped 16-state plant (ZPETC: ~1e-4 too)
    _check_allpass_mimo(d, u, 3e-4)
    assert d.preview == 1


# ------------------------------------------------------------------ finite trials vs ZPETC
@pytest.mark.slow
def test_example7_finite_trial_convergence_beats_zpetc():
    from mimoilc.analysis.criteria import lifted_convergence
    from mimoilc.core.filters import ZeroPhaseFilter

    g = example7_plant()
    Q = ZeroPhaseFilter.butterworth(2, 0.03 * np.pi, 2, 1.0).squared()
    N = 200
    # the verdicts on either side of the theoretical boundary (spectral radius 1 of the
    # trial map), each from the library and from a lifted map built from powers of A
    for design, converges in ((design_mimo_zmetc, True), (design_mimo_zpetc, False)):
        L = design(g).filter
        lc = lifted_convergence(g, L, Q, N)
        M = _lifted_q(Q, N) @ (np.eye(2 * N) - _lifted_powers(L.lbar, N, L.preview)
                               @ _lifted_powers(g, N))
        rho = float(np.max(np.abs(np.linalg.eigvals(M))))
        assert lc.converges == converges and (rho < 1) == converges
        assert lc.spectral_radius == pytest.approx(rho, rel=1e-2)
        # away from the boundary by more than that tolerance: the verdict is not marginal
        assert abs(rho - 1) > 0.1


def _lifted_powers(m, N, shift=0):
    """Block Toeplitz matrix of ``z^shift m`` over N samples from h[k] = C A^(k-1) B."""
    p, q = m.shape
    h = [np.asarray(m.D, float)]
    AkB = np.asarray(m.B, float)
    for _ in range(1, N):
        h.append(m.C @ AkB)
        AkB = m.A @ AkB
    M = np.zeros((N * p, N * q))
    for k in range(N):
        for l in range(k + 1):
            M[k * p:(k + 1) * p, l * q:(l + 1) * q] = h[k - l]
    out = np.zeros_like(M)
    out[:(N - shift) * p] = M[shift * p:]
    return out


def _lifted_q(Q, N):
    """``kron(T^T T, I)`` (forward-backward) with T from the sos impulse response."""
    import scipy.signal

    imp = np.zeros(N)
    imp[0] = 1.0
    t = scipy.signal.sosfilt(np.array(Q.sos), imp)
    T = np.zeros((N, N))
    for k in range(N):
        T[k, :k + 1] = t[k::-1]
    QN = T @ T.T if Q.passes == "backward-forward" else T.T @ T
    return np.kron(QN, np.eye(Q.n_channels))


# ------------------------------------------------------------------ bad input
def test_mimo_refuses_bad_input():
    with pytest.raises(ContinuousTimeError):
        design_mimo_zmetc(control.ss(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))
    with pytest.raises(UnstableSystemError):
        design_mimo_zmetc(StateSpaceModel(np.diag([1.2, 0.5]), np.eye(2), np.eye(2),
                                          np.zeros((2, 2)), 1.0))
    with pytest.raises(NotSquareError, match="ZMETC"):
        design_mimo_zmetc(StateSpaceModel(0.5 * np.eye(2), np.ones((2, 1)), np.eye(2),
                                          np.zeros((2, 1)), 1.0))
    tf = control.tf([[[1, 0, 0], [1]], [[0], [1]]], [[[1, 0.5], [1, 0.2]], [[1], [1, 0.1]]], 1.0)
    with pytest.raises(ImproperSystemError):
        design_mimo_zmetc(tf)
    with pytest.raises(OptionError):
        design_mimo_zmetc(example7_plant(), mfd_method="nope")
    # a zero at z = -1 in one channel cannot be mirrored
    g1 = StateSpaceModel.from_zpk([-1.0], [0.5, 0.0], 0.3, 1.0)
    g2 = StateSpaceModel.from_zpk([0.2], [0.6, 0.0], 1.0, 1.0)
    with pytest.raises(DesignError, match="unit circle"):
        design_mimo_zmetc(g1.append(g2))
